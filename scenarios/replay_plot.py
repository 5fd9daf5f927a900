"""The time–position–speed diagram of a replay (``replay --plot OUT.png``).

One panel per lane (the ramp with its acceleration lane, the outer lane and, for the
contacts and gaps found there, the inner lane): time across, SPEC x up, one line per
vehicle coloured by its speed, as SUMO executed the run (``replay_export.Recording``).
The merge, the start of every gap violation and every collision are marked where they
happened.  The PNG's bytes depend on the inputs alone: a fixed style, size and dpi, and
no software or date stamp in its metadata.
"""

from __future__ import annotations

import io
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.network import geometry
from mergeproof.scenarios.replay_export import Recording, file_stem
from mergeproof.scenarios.scenario import Scenario
from mergeproof.strategies.plan import LANES

PANELS = ("inner", "outer", "ramp")  # top to bottom, as the lanes lie on the road
DPI = 100
SIZE_IN = (11.0, 9.0)


@dataclass(frozen=True)
class Mark:
    """An event drawn on the diagram: where (lane, x) and when it happened."""

    kind: str  # "merge", "gap_violation" or "collision"
    lane: str
    t: float
    x: float
    label: str


def _at(rec: Recording, vid: str, t: float) -> tuple[str, float] | None:
    """(logical lane, x) of ``vid`` at the step nearest ``t``, or None if it was not on the road."""
    k = round(t / rec.dt)
    if not 0 <= k < len(rec.steps):
        return None
    got = rec.steps[k][1].get(vid)
    if got is None:
        return None
    return geometry(rec.scenario.world()).from_sumo(got[0], got[1])


def marks(rec: Recording) -> list[Mark]:
    """The merge, the first instant of every gap violation (at its follower) and every
    collision (at its victim), from the replay result and the recorded positions."""
    res = rec.result
    out: list[Mark] = []
    if res.get("merged"):
        out.append(Mark("merge", "outer", res["merge_time"], res["merge_x"], f"{rec.scenario.target} merges"))
    for v in res.get("gap_violations", []):
        where = _at(rec, v["follower"], v["time"])
        if where is not None:
            out.append(Mark("gap_violation", where[0], v["time"], where[1],
                            f"gap {v['follower']}→{v['leader']} {v['gap']:.2f} m"))
    for c in res.get("collisions", []):
        where = _at(rec, c["victim"], c["time"])
        if where is not None:
            label = f"contact {c['collider']}→{c['victim']}"
            out.append(Mark("collision", where[0], c["time"], where[1], label))
    return out


STYLE = {  # marker, colour, size
    "merge": ("*", "#1a7f37", 180),
    "gap_violation": ("v", "#d97706", 70),
    "collision": ("X", "#cf222e", 140),
}


def render(rec: Recording) -> bytes:
    """The diagram of ``rec`` as PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import style
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    P = rec.scenario.world()
    v_max = float(P.v_max)
    norm = Normalize(0.0, v_max)
    tracks = rec.logical()
    with style.context("default"):
        fig = Figure(figsize=SIZE_IN, dpi=DPI)
        FigureCanvasAgg(fig)
        axes = fig.subplots(len(PANELS), 1, sharex=True)
        line_set = None
        for ax, lane in zip(axes, PANELS, strict=True):
            for vid in sorted(tracks):
                runs = _runs(tracks[vid], lane)
                for run in runs:
                    pts = [(t, x) for t, x, _ in run]
                    if len(pts) < 2:
                        ax.scatter([pts[0][0]], [pts[0][1]], c=[run[0][2]], cmap="viridis", norm=norm, s=4)
                        continue
                    segs = [[pts[i], pts[i + 1]] for i in range(len(pts) - 1)]
                    line_set = LineCollection(segs, cmap="viridis", norm=norm, linewidths=2)
                    line_set.set_array([run[i][2] for i in range(len(pts) - 1)])
                    ax.add_collection(line_set)
                if runs:
                    # At the end of its stretch, where the lines of a platoon have spread apart.
                    t1, x1, _ = runs[-1][-1]
                    ax.annotate(vid, (t1, x1), xytext=(3, 0), textcoords="offset points", fontsize=7)
            for m in marks(rec):
                if m.lane != lane:
                    continue
                marker, colour, size = STYLE[m.kind]
                ax.scatter([m.t], [m.x], marker=marker, c=colour, s=size, zorder=5, edgecolors="black",
                           linewidths=0.5)
                ax.annotate(m.label, (m.t, m.x), xytext=(6, -10), textcoords="offset points", fontsize=7,
                            color=colour)
            if lane == "ramp":
                ax.axhline(0.0, color="grey", linewidth=0.6, linestyle="--")
                ax.axhline(float(P.L_b), color="grey", linewidth=0.6, linestyle="--")
            ax.set_ylabel(f"{lane}: x (m)")
            ax.grid(True, linewidth=0.3)
            ax.autoscale_view()
        axes[-1].set_xlabel("t (s)")
        axes[-1].set_xlim(0.0, rec.scenario.horizon)
        res = rec.result
        fig.suptitle(f"{rec.scenario.name}: {rec.controller}, {res['verdict']}, path "
                     f"{' → '.join(res.get('path', [])) or '(none)'}", fontsize=10)
        if line_set is not None:
            fig.colorbar(line_set, ax=list(axes), label="speed (m/s)", shrink=0.8)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


def _runs(track: list[tuple[float, str, float, float]], lane: str) -> list[list[tuple[float, float, float]]]:
    """The stretches of consecutive steps a vehicle spends in ``lane``: (t, x, v) each."""
    if lane not in LANES:
        raise KeyError(lane)
    out: list[list[tuple[float, float, float]]] = []
    current: list[tuple[float, float, float]] = []
    for t, ln, x, v in track:
        if ln == lane:
            current.append((t, x, v))
        elif current:
            out.append(current)
            current = []
    if current:
        out.append(current)
    return out


def plot(rec: Recording, out: str) -> Path:
    """Write the diagram of ``rec`` to ``out`` (whole or not at all)."""
    data = render(rec)
    target = Path(out)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), 0o644)
            fh.write(data)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def plot_paths(out: str, names: list[str]) -> list[str]:
    """Where each scenario's diagram goes: ``out`` itself for one scenario; for several,
    ``out`` with ``-<file stem of its name>`` before the suffix (``d/x.png`` → ``d/x-a.png``)."""
    if len(names) == 1:
        return [out]
    p = Path(out)
    suffix = p.suffix or ".png"
    return [str(p.with_name(f"{p.stem if p.suffix else p.name}-{file_stem(n)}{suffix}")) for n in names]


def check_plot_out(out: str, scenarios: list[Scenario]) -> list[str]:
    """Before anything is simulated: where each scenario's diagram goes (``plot_paths``),
    refusing a directory, a name not ending in ``.png`` and two scenarios on one file."""
    if Path(out).is_dir():
        raise InputError(out, "--plot", "must be a file name ending in .png, not a directory")
    if Path(out).suffix.lower() != ".png":
        raise InputError(out, "--plot", "must end in .png (the diagram is a PNG image)")
    paths = plot_paths(out, [scn.name for scn in scenarios])
    seen: dict[str, str] = {}
    for scn, path in zip(scenarios, paths, strict=True):
        if path in seen:
            raise InputError(scn.source, "name", f"plots to {path}, as {seen[path]} does: "
                             "names must differ to plot several scenarios")
        seen[path] = scn.source
    return paths
