"""The SPEC §1 network built from plain XML with netconvert, and the SPEC x ↔ SUMO mapping.

Edges (all lane 0 = rightmost):

* ``main_in``  x ∈ [main_start, 0]: lane 0 outer, lane 1 inner
* ``ramp``     x ∈ [ramp_start, 0]: lane 0 ramp
* ``merge``    x ∈ [0, L_b]: lane 0 the parallel acceleration lane (no onward
  connection: a dead end at x = L_b), lane 1 outer, lane 2 inner
* ``main_out`` x ∈ [L_b, main_end]: lane 0 outer, lane 1 inner

Every edge carries an explicit ``length``: junction shapes then cannot shorten a lane,
so a lane position maps to SPEC x by one offset per edge.  ``--no-internal-links``
makes a vehicle pass from one edge's end straight to the next edge's start, which
keeps that mapping continuous (internal junction lanes would have lengths of their own).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import math
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from mergeproof.strategies.params import DEFAULT, Params

NET_FILE = "merge.net.xml"
NETCONVERT_OPTIONS = (
    "--no-internal-links",
    "--no-turnarounds",
    "--offset.disable-normalization",
    "--geometry.remove", "false",
    "--default.lanewidth", "3.2",
)
# Lateral offset of the acceleration lane's centre line from the outer lane's: the
# ramp's last node sits there so the drawn geometry is parallel (cosmetic only,
# lengths come from the explicit ``length`` attributes).
LANE_WIDTH = 3.2


@dataclass(frozen=True)
class Geometry:
    """Where each logical lane (SPEC §1) lies in SUMO: edges, lane indices and x offsets."""

    main_start: float
    main_end: float
    ramp_start: float
    L_b: float

    def edges(self) -> dict[str, tuple[float, float]]:
        """SUMO edge id -> [x_start, x_end] in SPEC coordinates."""
        return {
            "main_in": (self.main_start, 0.0),
            "ramp": (self.ramp_start, 0.0),
            "merge": (0.0, self.L_b),
            "main_out": (self.L_b, self.main_end),
        }

    def to_sumo(self, lane: str, x: float) -> tuple[str, float]:
        """SUMO lane id and lane position of a front bumper at SPEC ``x`` in ``lane``.

        A boundary x belongs to the upstream edge (position = its length), so a vehicle
        placed exactly at an edge end keeps its whole body on one edge.
        """
        if lane == "ramp":
            if x <= 0.0:
                return "ramp_0", x - self.ramp_start
            return "merge_0", x
        index = {"outer": 0, "inner": 1}[lane]
        if x <= 0.0:
            return f"main_in_{index}", x - self.main_start
        if x <= self.L_b:
            return f"merge_{index + 1}", x
        return f"main_out_{index}", x - self.L_b

    def from_sumo(self, lane_id: str, pos: float) -> tuple[str, float]:
        """Logical lane and SPEC x of SUMO lane ``lane_id`` at lane position ``pos``."""
        edge, _, idx = lane_id.rpartition("_")
        index = int(idx)
        if edge == "ramp":
            return "ramp", pos + self.ramp_start
        if edge == "merge":
            return ("ramp", "outer", "inner")[index], pos
        lane = ("outer", "inner")[index]
        if edge == "main_in":
            return lane, pos + self.main_start
        if edge == "main_out":
            return lane, pos + self.L_b
        raise KeyError(lane_id)

    def lane_offsets(self) -> dict[str, tuple[str, float]]:
        """SUMO lane id -> (logical lane, offset) with SPEC x = lane position + offset."""
        e = self.edges()
        return {
            "ramp_0": ("ramp", e["ramp"][0]),
            "main_in_0": ("outer", e["main_in"][0]),
            "main_in_1": ("inner", e["main_in"][0]),
            "merge_0": ("ramp", 0.0),
            "merge_1": ("outer", 0.0),
            "merge_2": ("inner", 0.0),
            "main_out_0": ("outer", e["main_out"][0]),
            "main_out_1": ("inner", e["main_out"][0]),
        }

    def lane_on_edge(self, edge: str, lane: str) -> str | None:
        """The SUMO lane id of logical ``lane`` on ``edge``, or None if it has none."""
        lanes = {"ramp": ("ramp",), "merge": ("ramp", "outer", "inner")}.get(edge, ("outer", "inner"))
        return f"{edge}_{lanes.index(lane)}" if lane in lanes else None

    def route(self, lane: str, x: float) -> tuple[str, ...]:
        """The edges a vehicle starting at (lane, x) drives to leave the network."""
        lane_id, _ = self.to_sumo(lane, x)
        edge = lane_id.rpartition("_")[0]
        order = ("ramp", "merge", "main_out") if edge == "ramp" else ("main_in", "merge", "main_out")
        return order[order.index(edge):]


def geometry(P: Params = DEFAULT) -> Geometry:
    return Geometry(float(P.main_start), float(P.main_end), float(P.ramp_start), float(P.L_b))


def _num(x: float) -> str:
    return repr(float(x))


def float_at_most(x: Fraction) -> float:
    """The largest float ≤ x.  SUMO's speeds are floats; float(v_max) rounds 250/9 up,
    and a vehicle at that speed is outside the proofs' domain (v ≤ v_max, exactly), so
    every speed cap handed to SUMO rounds down."""
    f = float(x)
    return f if Fraction(f) <= x else math.nextafter(f, -math.inf)


def network_xml(P: Params = DEFAULT) -> dict[str, str]:
    """The plain-XML inputs (file name -> text) of the network for ``P``."""
    g = geometry(P)
    w = LANE_WIDTH
    # Mainline centre line on y = 0 for the 2-lane edges; the 3-lane edge adds a lane
    # on the right, so the ramp joins one lane width below.
    nodes = {
        "m_start": (g.main_start, 0.0),
        "m_merge": (0.0, 0.0),
        "m_end_acc": (g.L_b, 0.0),
        "m_end": (g.main_end, 0.0),
        "r_start": (g.ramp_start * 0.9, -w - 60.0),
    }
    node_lines = [
        f'    <node id="{nid}" x="{_num(x)}" y="{_num(y)}" type="priority"/>' for nid, (x, y) in nodes.items()
    ]
    vmax, vramp = _num(float_at_most(P.v_max)), _num(float_at_most(P.v_ramp))
    # The inner lane admits CAVs only (SPEC §3.3): CAT is vClass truck.
    inner = '        <lane index="{i}" disallow="truck"/>'
    edges = [
        ("main_in", "m_start", "m_merge", 2, vmax, 3, g.edges()["main_in"], [inner.format(i=1)]),
        ("ramp", "r_start", "m_merge", 1, vramp, 1, g.edges()["ramp"], []),
        ("merge", "m_merge", "m_end_acc", 3, vmax, 3, g.edges()["merge"], [inner.format(i=2)]),
        ("main_out", "m_end_acc", "m_end", 2, vmax, 3, g.edges()["main_out"], [inner.format(i=1)]),
    ]
    edge_lines = []
    for eid, frm, to, lanes, speed, prio, (x0, x1), extra in edges:
        head = (
            f'    <edge id="{eid}" from="{frm}" to="{to}" numLanes="{lanes}" speed="{speed}" '
            f'priority="{prio}" length="{_num(x1 - x0)}" spreadType="right"'
        )
        if eid == "ramp":
            # Last stretch parallel to the mainline, at the acceleration lane's offset.
            (x0, y0), y = nodes["r_start"], _num(-2 * w)
            head += f' shape="{_num(x0)},{_num(y0)} -60.0,{y} 0.0,{y}"'
        edge_lines.append(head + (">" if extra else "/>"))
        if extra:
            edge_lines += extra + ["    </edge>"]
    conns = [
        ("ramp", 0, "merge", 0),
        ("main_in", 0, "merge", 1),
        ("main_in", 1, "merge", 2),
        ("merge", 1, "main_out", 0),
        ("merge", 2, "main_out", 1),
    ]
    conn_lines = [
        f'    <connection from="{a}" fromLane="{i}" to="{b}" toLane="{j}"/>' for a, i, b, j in conns
    ]
    return {
        "merge.nod.xml": "<nodes>\n" + "\n".join(node_lines) + "\n</nodes>\n",
        "merge.edg.xml": "<edges>\n" + "\n".join(edge_lines) + "\n</edges>\n",
        "merge.con.xml": "<connections>\n" + "\n".join(conn_lines) + "\n</connections>\n",
    }


def netconvert_binary() -> str:
    """netconvert from the eclipse-sumo wheel; importing libsumo repoints SUMO_HOME to a
    data folder without ``bin/``, so ``$SUMO_HOME/bin`` is not trusted."""
    try:
        import sumo  # the eclipse-sumo wheel

        candidate = Path(sumo.SUMO_HOME) / "bin" / "netconvert"
        if candidate.is_file():
            return str(candidate)
    except ImportError:
        pass
    import sumolib

    return sumolib.checkBinary("netconvert")


@functools.cache
def sumo_version() -> str:
    try:
        return importlib.metadata.version("eclipse-sumo")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def cache_root() -> Path:
    env = os.environ.get("MERGEPROOF_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "mergeproof"


def build_network(P: Params = DEFAULT) -> Path:
    """Build (once per inputs and SUMO version) and return the .net.xml for ``P``."""
    files = network_xml(P)
    digest = hashlib.sha256()
    digest.update(sumo_version().encode())
    digest.update(repr(NETCONVERT_OPTIONS).encode())
    for name in sorted(files):
        digest.update(name.encode() + b"\0" + files[name].encode() + b"\0")
    final = cache_root() / f"net-{digest.hexdigest()[:16]}"
    net = final / NET_FILE
    if net.is_file():
        return net
    final.parent.mkdir(parents=True, exist_ok=True)
    # Build in a private temp dir and rename it into place: a concurrent builder either
    # sees no directory or a complete one, never a half-written network.
    tmp = Path(tempfile.mkdtemp(prefix=".net-", dir=final.parent))
    try:
        for name, text in files.items():
            (tmp / name).write_text(text, encoding="utf-8")
        cmd = [
            netconvert_binary(),
            "--node-files", "merge.nod.xml",
            "--edge-files", "merge.edg.xml",
            "--connection-files", "merge.con.xml",
            "--output-file", NET_FILE,
            "--no-warnings",
            *NETCONVERT_OPTIONS,
        ]  # fmt: skip
        proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, check=False)
        if proc.returncode != 0 or not (tmp / NET_FILE).is_file():
            raise RuntimeError(f"netconvert failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
        try:
            os.rename(tmp, final)
        except OSError:
            # Another process won the race; its network is identical.
            if not net.is_file():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return net


__all__ = ["Geometry", "build_network", "geometry", "netconvert_binary", "network_xml"]
