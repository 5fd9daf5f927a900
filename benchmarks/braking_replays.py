"""Dense traffic in which mainline vehicles brake hard at awkward moments, in SUMO.

    .venv/bin/python benchmarks/braking_replays.py [--n 60] [--seed 0]

Seeded whole states of the domain (``verify.agreement.random_state``: up to 10 vehicles
per lane), in which one to three mainline vehicles outside R carry a SPEC §4 script:
full braking at their Table 1 deceleration for 1.5–4 s from an instant in [0.5, 20] s.
Each is replayed with ``reference``, ``none`` and ``paper``; the tally gives verdicts,
collisions, gap violations of ``reference`` that ``none`` does not also have, the
decisions outside the domain and the runtime shield's interventions by reason
(``scenarios.replay_shield.REASONS``).  Deterministic for a seed.
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from collections import Counter


def scenarios(n: int, seed: int) -> list:
    from mergeproof.scenarios.errors import InputError
    from mergeproof.scenarios.scenario import validate
    from mergeproof.strategies.domain import in_domain
    from mergeproof.strategies.params import DEFAULT as P
    from mergeproof.verify.agreement import random_state

    rng, out = random.Random(seed), []
    while len(out) < n:
        st = random_state(rng, P)
        main = [*st.outer, *st.inner]
        if len(main) < 6 or not in_domain(st, P):
            continue
        vehicles = []
        braking = {v.id for v in rng.sample(main, min(len(main), rng.randint(1, 3)))}
        for v in (st.R, *main):
            d = {"id": v.id, "type": v.vtype, "lane": v.lane, "x": float(v.x), "v": float(v.v)}
            if v.id in braking:
                t = round(rng.uniform(0.5, 20.0), 1)
                d["actions"] = [{"t": t, "accel": -float(P.types[v.vtype].decel),
                                 "for": round(rng.uniform(1.5, 4.0), 1)}]
            vehicles.append(d)
        try:
            out.append(validate({"format": "mergeproof.scenario/1", "name": f"braking-{len(out):03d}",
                                 "horizon": 40.0, "target": "R", "vehicles": vehicles}, "<braking>"))
        except InputError:
            continue  # a body that sticks out of the network (the domain's mainline starts at its edge)
    return out


def main(argv: list[str] | None = None) -> int:
    from mergeproof.scenarios.replay import Replayer

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    scns = scenarios(args.n, args.seed)
    res: dict[str, list[dict]] = {}
    with Replayer() as rp:
        for ctl in ("reference", "none", "paper"):
            res[ctl] = [rp.run(s, ctl) for s in scns]
    for ctl, rs in res.items():
        print(f"{ctl:<9} {dict(sorted(Counter(r['verdict'] for r in rs).items()))}  "
              f"collisions in {sum(1 for r in rs if r['collisions'])} runs")
    extra = 0
    for r, b in zip(res["reference"], res["none"], strict=True):
        pairs = {(g["leader"], g["follower"]) for g in b["gap_violations"]}
        extra += any((g["leader"], g["follower"]) not in pairs for g in r["gap_violations"])
    ds = [d for r in res["reference"] for d in r["decisions"]]
    print(f"reference: runs with a gap violation none does not have: {extra}; decisions {len(ds)}, "
          f"outside the domain {sum(1 for d in ds if not d['in_domain'])}; "
          f"merged {sum(1 for r in res['reference'] if r['merged'])} of {len(scns)}; "
          f"shield interventions {sum(len(r['shield']) for r in res['reference'])}")
    reasons = Counter(e["reason"] for r in res["reference"] for e in r["shield"])
    print(f"  shield interventions by reason: {dict(sorted(reasons.items()))}; "
          f"runs with one {sum(1 for r in res['reference'] if r['shield'])}")
    print(f"  ({len(scns)} scenarios, seed {args.seed}, {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
