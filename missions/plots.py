"""Figures in the style of Figures 10.3-10.6.

As in the chapter, the inertial y-axis is horizontal and x vertical (motion along x runs up
the page).  Legend of the dissertation: red dots = reference positions at the end of a panel,
blue curves = reference trajectories (here the tracked setpoints, with the actual paths of
non-ideal vehicles in thin grey), blue crosses = initial positions, green line and dot =
desired trajectory and current desired position, black dots = obstacles; targets are red
circles with their detection radius.  With delayed decisions, the teammates *as simulated by
the observer* (the Master) are dashed, as in Fig. 10.3.

The run is split into panels at the decision stamps (at most four panels), like the stages of
Fig. 10.3 and the sequence of Figs. 10.5-10.6.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from refswarm.missions.runner import RunResult


def panel_bounds(ticks: np.ndarray, stamps: list[int], n_ticks: int) -> list[tuple[int, int]]:
    """Sample-index ranges of the panels: stage boundaries at the decision stamps."""
    cuts = sorted({s for s in stamps if 0 < s < n_ticks})[:3]
    edges = [0] + cuts + [n_ticks]
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        i0 = int(np.searchsorted(ticks, a))
        i1 = int(np.searchsorted(ticks, b, side="right")) - 1
        if i1 > i0:
            out.append((i0, i1))
    return out or [(0, len(ticks) - 1)]


def legend_handles(
    delayed: bool, ideal: bool, obstacles: bool, targets: bool, observer: int
) -> list:
    """One legend entry per kind of line and marker in the figure."""
    L = Line2D
    handles = [
        L([], [], color="tab:blue", label="reference trajectories"),
        L([], [], marker="x", color="tab:blue", ls="", label="start (reference)"),
        L([], [], marker="o", color="red", ls="", ms=4, label="reference positions (panel end)"),
        L([], [], color="green", lw=0.8, label="desired trajectory"),
        L([], [], marker="o", color="green", ls="", ms=4, label="desired position"),
    ]
    if delayed:
        handles.append(L([], [], color="tab:orange", ls="--", label=f"as simulated by {observer}"))
    if not ideal:
        handles.append(L([], [], color="0.45", lw=0.6, label="actual (vehicle)"))
    if obstacles:
        handles.append(L([], [], marker="o", color="black", ls="", label="obstacles"))
    if targets:
        handles.append(L([], [], marker="o", color="red", ls="", mfc="none", ms=7, label="target"))
        handles.append(L([], [], color="red", ls=":", lw=0.6, label="detection radius"))
    handles.append(L([], [], ls="", label="x north points up, y east right (NED)"))
    return handles


def plot_run(result: RunResult, path: Path, decisions: list[dict]) -> Path:
    """Write ``path`` (PNG) for a finished run."""
    run_figure(result, decisions).savefig(path, dpi=110)
    return path


def run_figure(result: RunResult, decisions: list[dict]) -> Figure:
    """The run's figure (a matplotlib :class:`~matplotlib.figure.Figure`, no pyplot state)."""
    scn = result.scenario
    rec = result.recorder
    d = scn.plan.dim
    ticks = np.array(rec.ticks)
    sp = np.array(rec.setpoint)  # (s, n, d)
    act = np.array(rec.actual)[:, :, :d]
    des = np.array(rec.desired)
    views = np.array(rec.views)  # (s, veh, n, d)
    obs_i = scn.plan.index[scn.observer]
    stamps = [int(x["stamp_tick"]) for x in decisions]
    panels = panel_bounds(ticks, stamps, scn.n_ticks)
    delayed = any(
        any(a["received_s"] > x["stamp_s"] for a in x["applied"].values()) for x in decisions
    )
    ideal = all(
        getattr(v.mover, "ideal", type(v.mover).__name__ == "IdealMover") for v in scn.vehicles
    )
    allpts = np.concatenate([sp.reshape(-1, d), des.reshape(-1, d)])
    if scn.plan.obstacles.shape[0]:
        allpts = np.concatenate([allpts, scn.plan.obstacles])
    for tg in scn.targets:
        allpts = np.concatenate([allpts, tg.position[None, :d]])
    lo, hi = allpts.min(axis=0) - 2.0, allpts.max(axis=0) + 2.0
    mid = 0.5 * (lo + hi)
    half = np.maximum(0.5 * (hi - lo), 8.0)  # at least the +-8 m of Fig. 10.3
    lo, hi = mid - half, mid + half
    size = (max(6.5, 4.2 * len(panels)), 6.5)
    if hi[1] - lo[1] > 3.0 * (hi[0] - lo[0]):  # a wide area (survey): one panel
        panels = [(0, len(ticks) - 1)]
        size = (13.0, 13.0 * (hi[0] - lo[0]) / (hi[1] - lo[1]) + 2.0)
    fig = Figure(figsize=size)
    axes = fig.subplots(1, len(panels), squeeze=False)
    dt = scn.plan.dt
    for ax, (i0, i1) in zip(axes[0], panels, strict=True):
        seg = slice(i0, i1 + 1)
        # desired trajectories (green), one per distinct path
        for j in range(sp.shape[1]):
            ax.plot(des[seg, j, 1], des[seg, j, 0], color="green", lw=0.8, alpha=0.6)
            ax.plot(des[i1, j, 1], des[i1, j, 0], "o", color="green", ms=4)
        for j, v in enumerate(scn.vehicles):
            ax.plot(sp[seg, j, 1], sp[seg, j, 0], color="tab:blue", lw=1.1)
            if not ideal:
                ax.plot(act[seg, j, 1], act[seg, j, 0], color="0.45", lw=0.6)
            ax.plot(sp[i0, j, 1], sp[i0, j, 0], "x", color="tab:blue", ms=6)
            ax.plot(sp[i1, j, 1], sp[i1, j, 0], "o", color="red", ms=4)
            ax.annotate(
                str(v.id),
                (sp[i1, j, 1], sp[i1, j, 0]),
                fontsize=7,
                xytext=(3, 3),
                textcoords="offset points",
            )
            if delayed and j != obs_i:
                ax.plot(
                    views[seg, obs_i, j, 1],
                    views[seg, obs_i, j, 0],
                    "--",
                    color="tab:orange",
                    lw=0.9,
                )
        if scn.plan.obstacles.shape[0]:
            ob = scn.plan.obstacles
            ax.plot(ob[:, 1], ob[:, 0], "o", color="black", ms=5)
        for tg in scn.targets:
            ax.plot(tg.position[1], tg.position[0], "o", color="red", ms=7, mfc="none")
            th = np.linspace(0, 2 * np.pi, 120)
            r = tg.detection_radius
            ax.plot(
                tg.position[1] + r * np.sin(th),
                tg.position[0] + r * np.cos(th),
                ":",
                color="red",
                lw=0.6,
            )
        ax.set_xlim(lo[1], hi[1])
        ax.set_ylim(lo[0], hi[0])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("y (m), east")
        ax.set_ylabel("x (m), north: up (NED)")
        ax.set_title(f"t = {ticks[i0] * dt:.1f}-{ticks[i1] * dt:.1f} s", fontsize=9)
        ax.grid(True, lw=0.3)
    handles = legend_handles(
        delayed, ideal, scn.plan.obstacles.shape[0] > 0, bool(scn.targets), scn.observer
    )
    ncol = min(len(handles), 6 if len(panels) > 2 else 4)
    rows = -(-len(handles) // ncol)
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    fig.suptitle(f"{scn.mission.name} (seed {scn.seed})", fontsize=11)
    fig.tight_layout(rect=(0, 0.03 + 0.035 * rows, 1, 0.96))
    return fig


__all__ = ["legend_handles", "panel_bounds", "plot_run", "run_figure"]
