"""The libsumo side of a replay: SUMO's options, the routes file, and the one simulation
a process may hold (``Session``: started once, ``load``-ed anew for each scenario)."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any, Self
from xml.sax.saxutils import quoteattr

from mergeproof.scenarios.network import Geometry, float_at_most
from mergeproof.scenarios.scenario import Scenario
from mergeproof.strategies.params import Params

SEED = 42
# Emergency decelerations (m/s²): Table 1 gives only the comfort decel.  SUMO's vClass
# defaults (passenger 9, truck 7) let uncontrolled IDM traffic brake harder than its
# comfort limit to avoid contact, which the replay then reports as emergency braking
# instead of hiding it in a collision.
EMERGENCY_DECEL = {"CAV": 9.0, "CAT": 7.0}
VCLASS = {"CAV": "passenger", "CAT": "truck"}
SPEED_MODE_PLAN = 32  # all checks off, so the plan, not SUMO, decides the motion
SPEED_MODE_DEFAULT = 31
LC_MODE_PLAN = 0
LC_MODE_DEFAULT = 1621

# libsumo variable ids (libsumo.constants), fixed by the TraCI protocol; importing
# libsumo at module import would repoint SUMO_HOME before netconvert is located.
SPEED, LANE, POS = 0x40, 0x51, 0x56
SUBSCRIBED = (LANE, POS, SPEED)

#: One step's subscription results: vehicle id -> {variable id: value}.
Results = dict[str, dict[int, Any]]


def sumo_options(net: Path, routes: Path, P: Params) -> list[str]:
    """The SUMO command line of every replay (without the binary's name)."""
    return [
        "-n", str(net),
        "-r", str(routes),
        "--step-length", repr(float(P.step)),
        "--step-method.ballistic", "true",
        "--collision.mingap-factor", "0",
        "--collision.action", "warn",
        "--collision.check-junctions", "true",
        # A vehicle held at the dead end of the acceleration lane must stay visible.
        "--time-to-teleport", "-1",
        # Scenario speeds may exceed the ramp limit; SUMO otherwise refuses the departure.
        "--ignore-route-errors", "true",
        "--no-step-log", "true",
        "--no-warnings", "true",
        "--duration-log.disable", "true",
        "--seed", str(SEED),
    ]  # fmt: skip


def routes_xml(scn: Scenario, P: Params, geo: Geometry) -> str:
    """vTypes (Table 1) and every scenario vehicle departing at t = 0 at its exact state."""
    lines = ["<routes>"]
    for name, vt in P.types.items():
        lines.append(
            f'    <vType id="{name}" vClass="{VCLASS.get(name, "passenger")}" length="{float(vt.length)!r}" '
            f'accel="{float(vt.accel)!r}" decel="{float(vt.decel)!r}" '
            f'emergencyDecel="{EMERGENCY_DECEL.get(name, 9.0)!r}" maxSpeed="{float_at_most(P.v_max)!r}" '
            f'speedFactor="1" speedDev="0" carFollowModel="IDM" minGap="{float(P.idm_min_gap)!r}" '
            f'tau="{float(P.idm_tau)!r}" laneChangeModel="LC2013" lcStrategic="{float(P.lc_strategic)!r}" '
            f'lcCooperative="{float(P.lc_cooperative)!r}" lcSpeedGain="{float(P.lc_speed_gain)!r}" '
            f'collisionMinGapFactor="0"/>'
        )
    for veh in scn.vehicles:
        lane_id, pos = geo.to_sumo(veh.lane, veh.x)
        index = lane_id.rpartition("_")[2]
        edges = " ".join(geo.route(veh.lane, veh.x))
        lines.append(
            f'    <vehicle id={quoteattr(veh.id)} type="{veh.type}" depart="0" departLane="{index}" '
            f'departPos="{pos!r}" departSpeed="{float(veh.v)!r}" insertionChecks="none">'
            f'<route edges="{edges}"/></vehicle>'
        )
    lines.append("</routes>")
    return "\n".join(lines) + "\n"


def check_insertion(scn: Scenario, geo: Geometry, res: Results) -> None:
    """Every vehicle must be on the road at t = 0 at exactly its scenario state."""
    for veh in scn.vehicles:
        r = res.get(veh.id)
        if r is None:
            raise RuntimeError(f"{scn.source}: SUMO did not insert vehicle {veh.id!r} at t = 0")
        lane, x = geo.from_sumo(r[LANE], r[POS])
        if lane != veh.lane or abs(x - veh.x) > 1e-6 or abs(r[SPEED] - veh.v) > 1e-6:
            raise RuntimeError(
                f"{scn.source}: SUMO inserted {veh.id!r} at ({lane}, x={x}, v={r[SPEED]}),"
                f" not at ({veh.lane}, x={veh.x}, v={veh.v})"
            )


class Session:
    """Owns the libsumo simulation: ``start`` once, then ``load`` per scenario.

    libsumo holds one simulation per process.  A second session finding one already
    running reuses it (every run loads its own scenario anyway) and leaves closing it
    to whoever started it; a run after that owner closed starts anew.
    """

    def __init__(self) -> None:
        self.starts = 0
        self._owner = False
        self._tmp: Path | None = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the simulation if this session started it; remove its work directory."""
        import libsumo

        if self._owner and libsumo.isLoaded():
            libsumo.close()
        self._owner = False
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def workdir(self) -> Path:
        """This session's temporary directory (for the routes file), made on first use."""
        if self._tmp is None:
            self._tmp = Path(tempfile.mkdtemp(prefix="mergeproof-replay-"))
        return self._tmp

    def load(self, options: list[str]) -> None:
        """Load a simulation with ``options``, starting libsumo if none is running."""
        import libsumo

        if libsumo.isLoaded():
            libsumo.load(options)
        else:
            libsumo.start(["sumo", *options])
            self.starts += 1
            self._owner = True
