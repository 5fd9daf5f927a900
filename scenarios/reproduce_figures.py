"""The figures of the reproduction (Fig. 9–14 of the paper's §4) from the runs and
``table2.json``: trajectories, mainline speed over time, mainline delay per combination
beside the paper's and the no-ramp floor."""

from __future__ import annotations

from pathlib import Path
from typing import Any

FIG_COMBOS = ((1000, 600), (1400, 600))


def figures(doc: dict[str, Any], results: list[dict[str, Any]], out: Path) -> None:
    """Fig. 9–12 (seed 0 trajectories of ``FIG_COMBOS``), Fig. 13 (mainline speed per 30 s bin)
    and Fig. 14 (mainline delay per combination: floor, ours, the paper's) into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for res in results:
        s = res["spec"]
        if "trace" not in res or s["truck_share"] != doc["truck_share"]:
            continue
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=False)
        panels = ((1, "mainline outer lane"), (0, "ramp / acceleration lane"))
        for ax, (li, name) in zip(axes, panels, strict=True):
            pts = [p for p in res["trace"] if p[3] == li]
            if pts:
                sc = ax.scatter([p[0] for p in pts], [p[1] for p in pts], c=[p[2] * 3.6 for p in pts], s=1,
                                cmap="jet_r", vmin=0, vmax=100)
                fig.colorbar(sc, ax=ax, label="speed (km/h)")
            ax.set_xlabel("time (s)")
            ax.set_ylabel("x (m)")
            ax.set_title(name)
        fig.suptitle(f"{s['strategy']}: mainline {s['mainline']} veh/h/lane, ramp {s['ramp']} veh/h (seed 0)")
        fig.tight_layout()
        fig.savefig(out / f"fig09-12_{s['mainline']}_{s['ramp']}_{s['strategy']}.png", dpi=110)
        plt.close(fig)
    fig, axes = plt.subplots(1, len(FIG_COMBOS), figsize=(12, 4))
    for ax, (m, r) in zip(axes, FIG_COMBOS, strict=True):
        for res in results:
            s = res["spec"]
            same = s["seed"] == 0 and s["truck_share"] == doc["truck_share"]
            if (s["mainline"], s["ramp"]) == (m, r) and same:
                ser = res["speed_series"]
                ax.plot([p[0] for p in ser], [p[1] * 3.6 for p in ser], label=s["strategy"])
        ax.set_title(f"mainline {m} – ramp {r}")
        ax.set_xlabel("time after warm-up (s)")
        ax.set_ylabel("mean mainline speed (km/h)")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig13_mainline_speed.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(11, 4.5))
    labels = [f"{row['mainline']}/{row['ramp']}" for row in doc["rows"]]
    xs = range(len(labels))
    w = 0.16
    floors = [(row["floor"] or {}).get("mainline_delay") for row in doc["rows"]]
    series = (("no-ramp floor (ours)", floors, -2.0),
              ("none (ours)", [row["mainline_delay"]["none"] for row in doc["rows"]], -1.0),
              ("preemptive (ours)", [row["mainline_delay"]["preemptive"] for row in doc["rows"]], 0.0),
              ("none (paper)", [row["paper_mainline_delay"]["none"] for row in doc["rows"]], 1.0),
              ("preemptive (paper)", [row["paper_mainline_delay"]["preemptive"] for row in doc["rows"]], 2.0))
    for name, vals, k in series:
        ax.bar([x + k * w for x in xs], [v if v is not None else 0.0 for v in vals], w, label=name)
    ax.set_xticks(list(xs), labels)
    ax.set_xlabel("mainline (veh/h/lane) / ramp (veh/h)")
    ax.set_ylabel("mean mainline delay (s)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig14_mainline_delay.png", dpi=110)
    plt.close(fig)
