"""A replay written out as a SUMO configuration that sumo-gui opens on its own.

sumo-gui runs no Python, so neither the controller nor its shield can act there.  What
SUMO 1.28 reads on its own is the fcd-replay device (``--device.fcd-replay.files``):
it builds every vehicle of an FCD file and moves it, every step, to the lane and
position recorded there.  The export therefore records the libsumo replay at every
step (through the run's observer, so the replay itself is the one ``replay`` runs) and
writes it as that FCD file: opened in sumo-gui, the exported run is the replay, step
for step, for every vehicle (planned, scripted, braked by the shield or driven by IDM).
The planned trajectories of every decision are written beside it as FCD data.

``README`` below is the text of ``README.txt``: what the exported run does and does
not reproduce.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from mergeproof.scenarios.atomic import write_atomic
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.network import Geometry, build_network, float_at_most, geometry
from mergeproof.scenarios.replay import Replayer
from mergeproof.scenarios.replay_run import decide, merge_state
from mergeproof.scenarios.replay_sumo import LANE, POS, SEED, SPEED, Results, routes_xml
from mergeproof.scenarios.replay_tracks import tracks
from mergeproof.scenarios.scenario import Scenario
from mergeproof.strategies.state import Vehicle

#: One vehicle at one step: SUMO lane id, lane position (m), speed (m/s).
Sample = tuple[str, float, float]

README = """\
A mergeproof replay written for sumo-gui.  For each exported scenario NAME:

    sumo-gui -c NAME.sumocfg      (or   sumo -c NAME.sumocfg   without a window)

Files
  NAME.sumocfg         the configuration: network, vehicle types, the recorded run
  NAME.net.xml         the network of the replay (SPEC section 1), copied
  NAME.rou.xml         the vehicle types of the replay (Table 1); loaded as an
                       additional file, because the fcd-replay device needs them
                       when it starts (it builds the vehicles itself)
  NAME.replay.fcd.xml  the replay as SUMO executed it: every vehicle's lane, lane
                       position and speed at every step of the scenario's horizon
  NAME.plan.fcd.xml    the controller's planned trajectories (FCD format, data only):
                       at each step the plan then in force, for each planned vehicle
  NAME.scenario.json   the scenario file replayed
  NAME.result.json     the replay result (mergeproof.replay/1, with its trace)

What the exported run reproduces
  SUMO's fcd-replay device (--device.fcd-replay.files) builds every vehicle and
  moves it, at every step, to the lane and position the libsumo replay recorded, at
  the recorded speed: the motion of every vehicle, the controller's trajectories as
  executed, lane changes, the merge, the shield's braking, scripted actions, and the
  contacts (SUMO warns of a collision at the step the replay registered it).

What it does not reproduce
  Nothing is simulated anew: car following (IDM), lane changing (LC2013), the
  controller and its runtime shield do not act in the exported run, so changing a
  vehicle or a parameter there changes no other vehicle's reaction.  At t = 0 the
  speeds shown are SUMO's departure defaults (the device sets no departure speed);
  from the first step on they are the recorded ones, and that jump makes SUMO warn of
  emergency braking in the first step.  SUMO places each vehicle on its lane by
  coordinates, within 1 mm of the record.  The planned trajectories are not drawn
  in sumo-gui: compare them as data with the executed ones (same format), e.g.
      python $SUMO_HOME/tools/plot_trajectories.py NAME.plan.fcd.xml \\
          NAME.replay.fcd.xml -t td -o NAME-td.png
  Where the runtime shield handed a plan back, the plan file still holds it until
  the next decision.
"""


@dataclass
class Recording:
    """One replay and what SUMO did at every step: ``steps[k]`` = (t, {id: Sample})."""

    scenario: Scenario
    controller: str
    result: dict[str, Any]
    dt: float
    steps: list[tuple[float, dict[str, Sample]]] = field(default_factory=list)

    def observe(self, t: float, res: Results) -> None:
        """The replay's observer: keep this step's lane, position and speed of every vehicle."""
        self.steps.append((t, {vid: (r[LANE], r[POS], r[SPEED]) for vid, r in res.items()}))

    def logical(self) -> dict[str, list[tuple[float, str, float, float]]]:
        """Per vehicle, (t, logical lane, SPEC x, v) at every step it was on the road."""
        geo = geometry(self.scenario.world())
        out: dict[str, list[tuple[float, str, float, float]]] = {}
        for t, row in self.steps:
            for vid, (lane_id, pos, v) in row.items():
                lane, x = geo.from_sumo(lane_id, pos)
                out.setdefault(vid, []).append((t, lane, x, v))
        return out


def record(scn: Scenario, controller: str, replayer: Replayer | None = None) -> Recording:
    """Replay ``scn`` under ``controller`` and keep every step (in ``replayer`` if given)."""
    rec = Recording(scn, controller, {}, float(scn.world().step))
    if replayer is not None:
        rec.result = replayer.run(scn, controller, observe=rec.observe)
    else:
        with Replayer() as rp:
            rec.result = rp.run(scn, controller, observe=rec.observe)
    return rec


def planned(rec: Recording) -> list[tuple[float, dict[str, tuple[str, float, float]]]]:
    """At every step, the plan in force: {id: (logical lane, x, v)} of its vehicles.

    The decisions are taken again on the recorded states (the controller is a pure
    function of the state; the replay hands it the same one), each checked against the
    path the replay logged.  A plan is in force from its decision to the next one, to
    its hand-over (merge + plan_hold) or to the horizon, whichever comes first.
    """
    scn, P = rec.scenario, rec.scenario.world()
    dt, k_end = rec.dt, len(rec.steps) - 1
    geo, v_max = geometry(P), float_at_most(P.v_max)
    types = {v.id: v.type for v in scn.vehicles}
    decisions = rec.result.get("decisions", [])
    starts = [round(d["t"] / dt) for d in decisions] + [k_end + 1]
    out: list[tuple[float, dict[str, tuple[str, float, float]]]] = [(t, {}) for t, _ in rec.steps]
    for i, d in enumerate(decisions):
        k = starts[i]
        state = []
        for vid, (lane_id, pos, v) in rec.steps[k][1].items():
            lane, x = geo.from_sumo(lane_id, pos)
            state.append(Vehicle(vid, types[vid], lane, x, v))
        plan = decide(merge_state(scn.target, state, P, scn.scripted), rec.controller, P)
        if list(plan.path) != d["path"]:
            raise RuntimeError(f"{scn.source}: decision at t={d['t']} gives {list(plan.path)} again, "
                               f"the replay logged {d['path']}")
        stop = starts[i + 1] - 1
        if plan.merge_time is not None and plan.vehicles:
            stop = min(stop, k + math.ceil((float(plan.merge_time) + float(P.plan_hold)) / dt - 1e-9) - 1)
        for tr in tracks(plan, k * dt, v_max, (k, k_end, dt)).values():
            if tr.id in scn.scripted:
                continue  # the script wins over a plan that includes it (the replay's rule)
            for j in range(k, stop + 1):
                lane = tr.to_lane if j >= tr.k_switch and tr.to_lane else tr.lane
                out[j][1][tr.id] = (lane, tr.px[j - k], tr.pv[j - k])
    return out


def on_road(geo: Geometry, lane: str, x: float) -> bool:
    """Whether a planned front bumper lies on the network (a plan may run past its end)."""
    if lane == "ramp":
        return geo.ramp_start <= x <= geo.L_b
    return geo.main_start <= x <= geo.main_end


def file_stem(name: str) -> str:
    """A scenario name as a file name: letters, digits, ``.``, ``_`` and ``-`` kept, the rest ``_``."""
    stem = re.sub(r"[^A-Za-z0-9._-]", "_", name).lstrip(".")
    return stem or "scenario"


def check_export_dir(out: str, scenarios: list[Scenario]) -> dict[str, str]:
    """Before anything is simulated: ``out`` can be a directory and the scenarios' file
    names do not clash there.  Returns source -> file stem."""
    if Path(out).exists() and not Path(out).is_dir():
        raise InputError(out, "--export", "must be a directory (a file of that name exists)")
    stems: dict[str, str] = {}
    seen: dict[str, str] = {}
    for scn in scenarios:
        stem = file_stem(scn.name)
        if stem in seen:
            raise InputError(scn.source, "name", f"exports to {stem}.sumocfg, as {seen[stem]} does: "
                             "names must differ to export several scenarios into one directory")
        seen[stem] = scn.source
        stems[scn.source] = stem
    return stems


class _Places:
    """SUMO lane id and lane position -> network coordinates (x, y).

    Lanes carry explicit lengths (``network``) that junction shapes do not shorten, so
    a lane position is scaled to the drawn shape before it is placed on it."""

    def __init__(self, net: Path) -> None:
        import sumolib

        self.net = sumolib.net.readNet(str(net))
        self.geomhelper = sumolib.geomhelper
        self.cache: dict[str, tuple[Any, float]] = {}

    def xy(self, lane_id: str, pos: float) -> tuple[float, float, float]:
        """(x, y, heading): the heading in SUMO's degrees (0 north, clockwise), the lane's there."""
        got = self.cache.get(lane_id)
        if got is None:
            lane = self.net.getLane(lane_id)
            shape = lane.getShape()
            got = self.cache[lane_id] = (shape, self.geomhelper.polyLength(shape) / lane.getLength())
        shape, scale = got
        x, y = self.geomhelper.positionAtShapeOffset(shape, pos * scale)
        rot = self.geomhelper.rotationAtShapeOffset(shape, pos * scale)
        return float(x), float(y), round((90.0 - math.degrees(rot)) % 360.0, 6) + 0.0


def fcd_xml(steps: list[tuple[float, dict[str, Sample]]], types: dict[str, str], places: _Places) -> str:
    """An FCD file (the format of SUMO's ``--fcd-output``) of ``steps``."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<fcd-export>"]
    for t, row in steps:
        lines.append(f'    <timestep time="{t:.3f}">')
        for vid in sorted(row):
            lane_id, pos, v = row[vid]
            x, y, angle = places.xy(lane_id, pos)
            # Attributes in the order SUMO writes them: SUMO's tools read them by position.
            lines.append(f'        <vehicle id={quoteattr(vid)} x="{x!r}" y="{y!r}" angle="{angle!r}" '
                         f'type="{types[vid]}" speed="{float(v)!r}" pos="{float(pos)!r}" lane="{lane_id}"/>')
        lines.append("    </timestep>")
    lines.append("</fcd-export>")
    return "\n".join(lines) + "\n"


def sumocfg_xml(stem: str, dt: float, horizon: float) -> str:
    """The configuration of the exported run: the replay's SUMO options, the recorded run."""
    opts = [
        ("input", [("net-file", f"{stem}.net.xml"), ("additional-files", f"{stem}.rou.xml")]),
        ("time", [("begin", "0"), ("end", repr(float(horizon))), ("step-length", repr(dt))]),
        ("processing", [
            ("step-method.ballistic", "true"),
            ("collision.action", "warn"),
            ("collision.mingap-factor", "0"),
            ("collision.check-junctions", "true"),
            ("time-to-teleport", "-1"),
            # A recorded vehicle must appear where and when it was, whatever its neighbours.
            ("insertion-checks", "none"),
            ("ignore-route-errors", "true"),
        ]),
        ("fcd_replay_device", [("device.fcd-replay.files", f"{stem}.replay.fcd.xml")]),
        ("report", [("duration-log.disable", "true"), ("no-step-log", "true")]),
        # sumo-gui only (sumo accepts and ignores it): 0.1 s of wall time per step.
        ("gui_only", [("delay", "100")]),
        ("random_number", [("seed", str(SEED))]),
    ]  # fmt: skip
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<configuration>"]
    for section, items in opts:
        lines.append(f"    <{section}>")
        lines += [f"        <{k} value={quoteattr(v)}/>" for k, v in items]
        lines.append(f"    </{section}>")
    lines.append("</configuration>")
    return "\n".join(lines) + "\n"


def types_xml(scn: Scenario) -> str:
    """The replay's vTypes (Table 1), the same lines as its own routes file."""
    P = scn.world()
    body = [ln for ln in routes_xml(scn, P, geometry(P)).splitlines() if ln.lstrip().startswith("<vType")]
    return "<routes>\n" + "\n".join(body) + "\n</routes>\n"


def export(rec: Recording, out: str, stem: str) -> list[Path]:
    """Write the exported run of ``rec`` into directory ``out`` (files named ``stem.*``)."""
    scn = rec.scenario
    P = scn.world()
    net = build_network(P)
    places = _Places(net)
    geo: Geometry = geometry(P)
    types = {v.id: v.type for v in scn.vehicles}
    plan_steps = [(t, {vid: (*geo.to_sumo(lane, x), v) for vid, (lane, x, v) in row.items()
                       if on_road(geo, lane, x)})
                  for t, row in planned(rec)]
    texts = {
        f"{stem}.sumocfg": sumocfg_xml(stem, rec.dt, scn.horizon),
        f"{stem}.rou.xml": types_xml(scn),
        f"{stem}.replay.fcd.xml": fcd_xml(rec.steps, types, places),
        f"{stem}.plan.fcd.xml": fcd_xml(plan_steps, types, places),
        f"{stem}.result.json": json.dumps(rec.result, indent=2) + "\n",
        "README.txt": README,
    }
    if scn.source and Path(scn.source).is_file():
        texts[f"{stem}.scenario.json"] = Path(scn.source).read_text(encoding="utf-8")
    target = Path(out)
    target.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in texts.items():
        write_atomic(target / name, text)
        written.append(target / name)
    # The network is copied byte for byte (the cache's file is the one the replay loaded).
    tmp = target / f".{stem}.net.xml.tmp"
    shutil.copyfile(net, tmp)
    tmp.replace(target / f"{stem}.net.xml")
    written.append(target / f"{stem}.net.xml")
    return sorted(written)
