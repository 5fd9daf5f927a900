"""Replay of scenarios in SUMO through libsumo (SPEC §5, ``mergeproof.replay/1``).

One libsumo process serves every scenario: it is started once and ``load``-ed anew
for each run.  All measurements are in SPEC coordinates per logical lane, so pairs
that span the ramp / acceleration / mainline edges are measured like any other.

The work is split by job: ``replay_sumo`` (SUMO options, routes, the libsumo session),
``replay_tracks`` (planned motions as SUMO executes them), ``replay_metrics`` (what each
step measures), ``replay_shield`` (reference's runtime shield, Ref-12), ``replay_run``
(the step loop) and ``replay_result`` (the verdict and the result object).  This module
is the public face: ``Replayer``, ``replay_scenario``, ``replay_files``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mergeproof.scenarios.campaign import Campaign, split
from mergeproof.scenarios.replay_result import FORMAT
from mergeproof.scenarios.replay_run import CONTROLLERS, Observer, check_controller, merge_state, run_scenario
from mergeproof.scenarios.replay_sumo import (
    LC_MODE_DEFAULT,
    LC_MODE_PLAN,
    SPEED_MODE_DEFAULT,
    SPEED_MODE_PLAN,
    Session,
    routes_xml,
    sumo_options,
)
from mergeproof.scenarios.replay_tracks import Track, complete_lane_change, tracks
from mergeproof.scenarios.scenario import Scenario
from mergeproof.strategies.plan import Plan

ProgressFn = Callable[[int, int, str, dict[str, Any]], None]
CHUNK = 4  # fewest files of a work unit on a worker


class Replayer(Session):
    """A libsumo session that replays scenarios (``Session``: started once, loaded per run)."""

    def run(
        self, scn: Scenario, controller: str, plan_override: Plan | None = None,
        observe: Observer | None = None, guard: bool = False,
    ) -> dict[str, Any]:
        """Replay ``scn`` under ``controller``; ``plan_override`` (tests) replaces the
        controller's first decision (no re-plans follow it), followed blind unless
        ``guard`` puts it under reference's runtime shield; ``observe`` (tests) is
        called with (t, subscription results) after every step."""
        return run_scenario(self, scn, controller, plan_override, observe, guard)


def replay_scenario(scn: Scenario, controller: str, replayer: Replayer | None = None) -> dict[str, Any]:
    """Replay one scenario (in ``replayer`` if given, else in a Replayer of its own)."""
    if replayer is not None:
        return replayer.run(scn, controller)
    with Replayer() as rp:
        return rp.run(scn, controller)


def replay_chunk(job: tuple[list[str], list[Scenario], str]) -> list[dict[str, Any]]:
    """One work unit of ``replay_files``: scenarios (from the files named, which the
    worker need not see) replayed in one libsumo session.  A replay starts from a fresh
    ``load`` whatever ran before it in the session, so how the files are split into
    chunks does not change any result."""
    _, scns, controller = job
    with Replayer() as rp:
        return [rp.run(scn, controller) for scn in scns]


def replay_files(
    paths: list[str], controller: str, progress: ProgressFn | None = None, pool: Campaign | None = None
) -> list[dict[str, Any]]:
    """Replay every scenario file under ``paths``.  All files are loaded and validated
    first, so an ``InputError`` comes before anything is simulated.  Each result also
    carries ``source`` (the file) and ``expect`` (its expected verdict or None).
    ``pool`` (``scenarios.campaign``) runs contiguous chunks of the files, one libsumo
    session each, on its workers; the results come back in file order."""
    from mergeproof.scenarios.files import collect
    from mergeproof.scenarios.scenario import load

    check_controller(controller)
    files = collect(paths)
    scenarios = [load(p) for p in files]
    pool = pool or Campaign()
    # A libsumo session costs about five replays: chunks of at least CHUNK files, a few
    # per slot so that the workers finish together (one session here in this process).
    parts = 1 if pool.executor is None else min(4 * pool.slots, -(-len(files) // CHUNK))
    chunks = split(list(zip(files, scenarios, strict=True)), parts)
    jobs = [([p for p, _ in chunk], [scn for _, scn in chunk], controller) for chunk in chunks]
    out: list[dict[str, Any]] = []
    for chunk, results in zip(chunks, pool.map(replay_chunk, jobs, lambda j: ", ".join(j[0])), strict=True):
        for (path, scn), res in zip(chunk, results, strict=True):
            res["source"] = path
            res["expect"] = scn.expect.get(controller)
            out.append(res)
            if progress is not None:
                progress(len(out), len(files), path, res)
    return out


__all__ = [
    "CONTROLLERS",
    "FORMAT",
    "LC_MODE_DEFAULT",
    "LC_MODE_PLAN",
    "SPEED_MODE_DEFAULT",
    "SPEED_MODE_PLAN",
    "ProgressFn",
    "Replayer",
    "Track",
    "complete_lane_change",
    "merge_state",
    "replay_chunk",
    "replay_files",
    "replay_scenario",
    "routes_xml",
    "sumo_options",
    "tracks",
]
