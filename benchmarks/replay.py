"""Replay throughput: scenarios per second on one core, 40 s horizons.

Runs over ``scenarios/corpus`` if it holds scenario files, else over generated
traffic; compares each controller's replay with bare SUMO stepping of the same
scenarios (controller ``none`` semantics: load, insert, step, nothing measured).

    .venv/bin/python -m benchmarks.replay [--n 40] [--seed 1]
"""

from __future__ import annotations

import argparse
import random
import tempfile
import time
from pathlib import Path

from mergeproof.scenarios.network import build_network, geometry
from mergeproof.scenarios.replay import Replayer, routes_xml, sumo_options
from mergeproof.scenarios.scenario import Scenario, load, validate

CORPUS = Path(__file__).resolve().parent.parent / "scenarios" / "corpus"
HORIZON = 40.0


def generated(n: int, seed: int, spacing: tuple[float, float] = (35.0, 90.0)) -> list[Scenario]:
    """Two-lane traffic over x in [-700, 400] (front-to-front spacing drawn from
    ``spacing``, m) and one ramp vehicle R."""
    rng = random.Random(seed)
    out = []
    for k in range(n):
        vehicles = [{"id": "R", "type": "CAV" if rng.random() < 0.6 else "CAT", "lane": "ramp",
                     "x": rng.uniform(-150.0, -20.0), "v": rng.uniform(12.0, 16.6)}]  # fmt: skip
        for lane in ("outer", "inner"):
            x = rng.uniform(-700.0, -600.0)
            i = 0
            while x < 400.0:
                vtype = "CAT" if lane == "outer" and rng.random() < 0.25 else "CAV"
                vehicles.append({"id": f"{lane[0]}{i}", "type": vtype, "lane": lane, "x": round(x, 3),
                                 "v": rng.uniform(20.0, 26.0)})  # fmt: skip
                x += rng.uniform(*spacing)
                i += 1
        doc = {"format": "mergeproof.scenario/1", "name": f"bench-{k:03d}", "horizon": HORIZON,
               "target": "R", "vehicles": vehicles}  # fmt: skip
        out.append(validate(doc, f"<bench-{k}>"))
    return out


def corpus() -> list[Scenario]:
    files = sorted(CORPUS.rglob("*.json")) if CORPUS.is_dir() else []
    return [load(p) for p in files]


def bare_sumo(scns: list[Scenario], tmp: Path) -> float:
    """Seconds to load and step every scenario with nothing read back."""
    import libsumo

    t0 = time.perf_counter()
    for scn in scns:
        P = scn.world()
        routes = tmp / "bare.rou.xml"
        routes.write_text(routes_xml(scn, P, geometry(P)), encoding="utf-8")
        opts = sumo_options(build_network(P), routes, P)
        libsumo.load(opts) if libsumo.isLoaded() else libsumo.start(["sumo", *opts])
        for _ in range(round(scn.horizon / float(P.step)) + 1):
            libsumo.simulationStep()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="generated scenarios (without a corpus)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--controllers", default="none,reference,paper")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--spacing", default="35,90", help="generated traffic: min,max spacing in m")
    args = ap.parse_args()
    lo, hi = (float(v) for v in args.spacing.split(","))
    scns = corpus() or generated(args.n, args.seed, (lo, hi))
    src = "corpus" if CORPUS.is_dir() and any(CORPUS.rglob("*.json")) else "generated"
    scns = [s for s in scns if s.horizon == HORIZON] or scns
    n_veh = sum(len(s.vehicles) for s in scns) / len(scns)
    print(f"{len(scns)} {src} scenarios, {n_veh:.1f} vehicles each, horizon {scns[0].horizon:g} s")
    for scn in scns[:1]:
        build_network(scn.world())  # the network build is not part of the figures
    controllers = args.controllers.split(",")
    with Replayer() as rp, tempfile.TemporaryDirectory() as tmp_dir:
        rp.run(scns[0], "none")  # warm-up: libsumo start
        tmp = Path(tmp_dir)
        # Rounds interleave bare stepping and every controller, so a slow spell of a
        # shared machine hits all of them alike; the best round of each is reported,
        # and the ratio is also given per round (median), which drift cannot bias.
        times: dict[str, list[float]] = {"bare": [], **{c: [] for c in controllers}}
        verdicts: dict[str, dict[str, int]] = {}
        for _ in range(args.repeat):
            times["bare"].append(bare_sumo(scns, tmp))
            for controller in controllers:
                t0 = time.perf_counter()
                counts: dict[str, int] = {}
                for scn in scns:
                    v = rp.run(scn, controller)["verdict"]
                    counts[v] = counts.get(v, 0) + 1
                times[controller].append(time.perf_counter() - t0)
                verdicts[controller] = counts
    base = min(times["bare"])
    print(f"bare SUMO stepping: {len(scns) / base:7.2f} scenarios/s (load, step; nothing read back)")
    for controller in controllers:
        best = min(times[controller])
        per_round = sorted(c / b for c, b in zip(times[controller], times["bare"], strict=True))
        median = per_round[len(per_round) // 2]
        vs_none = ""
        if controller != "none" and "none" in times:
            vs_none = f", ratio to replay without controller {best / min(times['none']):5.2f}"
        counts = dict(sorted(verdicts[controller].items()))
        print(f"{controller:>9}: {len(scns) / best:7.2f} scenarios/s, ratio to bare SUMO {best / base:5.2f}"
              f" (median of rounds {median:5.2f}){vs_none}, verdicts {counts}")  # fmt: skip


if __name__ == "__main__":
    main()
