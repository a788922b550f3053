"""Lockstep run of a mission with every vehicle in one process (in-process transport).

Each tick ``k``: scheduled failures, then every live vehicle's :meth:`Vehicle.tick` in id
order (messages arrive at least one tick after they are sent, so the order does not matter),
then the ground-truth monitor (separation, clearance, target distances, tracking error, at
every tick) and, every ``record_every`` ticks, the recorder.  Vehicles never read the
monitor or the recorder (they are the ``truth/<id>`` side of DESIGN.md).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from refswarm.dynamics.compiled import kernel
from refswarm.missions.build import Scenario


@dataclass
class Monitor:
    """Per-tick ground truth over actual positions."""

    n: int
    n_targets: int
    safety: float
    min_sep: float = np.inf
    min_sep_t: float = 0.0
    min_clear: float = np.inf
    collisions: int = 0
    track_sq: float = 0.0
    track_count: int = 0
    target_min: np.ndarray = field(default=None)  # type: ignore[assignment]
    close_pairs: set = field(default_factory=set)
    final_sep: float = np.inf
    first_detection_s: float | None = None

    def __post_init__(self) -> None:
        self.target_min = np.full((max(self.n_targets, 0), self.n), np.inf)
        self._close: np.ndarray | None = None  # scratch of the compiled per-tick figures
        self._out = np.zeros(5)


@dataclass
class Recorder:
    """Samples for telemetry, plots and the transient metrics."""

    ticks: list[int] = field(default_factory=list)
    actual: list[np.ndarray] = field(default_factory=list)  # (n, 2d)
    setpoint: list[np.ndarray] = field(default_factory=list)  # (n, d)
    desired: list[np.ndarray] = field(default_factory=list)  # (n, d)
    control: list[np.ndarray] = field(default_factory=list)  # (n, d)
    views: list[np.ndarray] = field(default_factory=list)  # (n_veh, n, d) replica positions
    alive: list[np.ndarray] = field(default_factory=list)


@dataclass
class RunResult:
    scenario: Scenario
    recorder: Recorder
    monitor: Monitor
    wall_s: float


def tick_truth(v) -> np.ndarray:
    """One vehicle's ground truth that the monitor needs at every tick:
    ``[position (d), tracked setpoint (d), alive, targets detected]``.

    The in-process runner reads it directly; a vehicle process ships it on ``truth/<id>``.
    """
    return np.concatenate(
        [v.mover.position(), v.setpoint.p, [0.0 if v.lost else 1.0, float(len(v.detected))]]
    )


def sample_truth(v, k: int) -> np.ndarray:
    """One vehicle's recorder sample at tick ``k``: ``[actual state (2d), setpoint (d),
    desired (d), control (d), alive, its replica's view of every position (n d)]``."""
    t = k * v.replica.plan.dt
    return np.concatenate(
        [
            v.mover.position(),
            v.mover.velocity(),
            v.setpoint.p,
            v.replica.state.traj[v.i](t)[0],  # its own desired position only
            np.asarray(v.mover.control(), dtype=float).ravel(),
            [0.0 if v.lost else 1.0],
            v.replica.positions().ravel(),
        ]
    )


def record(rec: Recorder, k: int, rows: np.ndarray, n: int, d: int) -> None:
    """Append the samples ``rows`` (one :func:`sample_truth` row per vehicle) of tick ``k``."""
    rec.ticks.append(k)
    rec.actual.append(rows[:, : 2 * d].copy())
    rec.setpoint.append(rows[:, 2 * d : 3 * d].copy())
    rec.desired.append(rows[:, 3 * d : 4 * d].copy())
    rec.control.append(rows[:, 4 * d : 5 * d].copy())
    rec.alive.append(rows[:, 5 * d] > 0.5)
    rec.views.append(rows[:, 5 * d + 1 :].reshape(rows.shape[0], n, d).copy())


@kernel
def _truth_kernel(rows, d, safety, obstacles, targets, target_min, close, out):  # pragma: no cover
    """The per-tick monitor figures of :func:`observe`, compiled (pairs ``a < b`` in row order).

    ``out`` receives ``[min separation, min clearance, tracking error sum (added to its
    incoming value), pairs closer than safety, any detection]``; ``close[a, b]`` marks those
    pairs; ``target_min`` (targets, n) is lowered in place.
    """
    n = rows.shape[0]
    m = np.inf
    n_close = 0
    n_alive = 0
    for a in range(n):
        alive_a = rows[a, 2 * d] > 0.5
        n_alive += 1 if alive_a else 0
        for b in range(n):
            close[a, b] = False
        if not alive_a:
            continue
        for b in range(a + 1, n):
            if not rows[b, 2 * d] > 0.5:
                continue
            s = 0.0
            for c in range(d):
                e = rows[a, c] - rows[b, c]
                s += e * e
            dist = math.sqrt(s)
            m = min(m, dist)
            if dist < safety:
                close[a, b] = True
                n_close += 1
    out[0] = m if n_alive >= 2 else np.nan
    clear = np.inf
    for a in range(n):
        if not rows[a, 2 * d] > 0.5:
            continue
        for o in range(obstacles.shape[0]):
            s = 0.0
            for c in range(d):
                e = rows[a, c] - obstacles[o, c]
                s += e * e
            clear = min(clear, math.sqrt(s))
    out[1] = clear
    for g in range(targets.shape[0]):
        for a in range(n):
            s = 0.0
            for c in range(d):
                e = rows[a, c] - targets[g, c]
                s += e * e
            target_min[g, a] = min(target_min[g, a], math.sqrt(s))
    track = out[2]
    for a in range(n):
        if rows[a, 2 * d] > 0.5:
            s = 0.0
            for c in range(d):
                e = rows[a, c] - rows[a, d + c]
                s += e * e
            track += s
    out[2] = track
    out[3] = n_close
    det = 0.0
    for a in range(n):
        if rows[a, 2 * d + 1] > 0:
            det = 1.0
    out[4] = det


def observe(scn: Scenario, mon: Monitor, k: int, tail_from: int, rows: np.ndarray) -> None:
    """Update the monitor with the :func:`tick_truth` rows of every vehicle at tick ``k``."""
    d = scn.plan.dim
    t = k * scn.plan.dt
    rows = np.ascontiguousarray(rows, dtype=float)
    n = rows.shape[0]
    if mon._close is None or mon._close.shape[0] != n:
        mon._close = np.zeros((n, n), dtype=np.bool_)
        tg = np.zeros((len(scn.targets), d))
        for g in scn.targets:
            tg[g.index] = g.position[:d]
        mon._targets = tg
        mon._obst = np.ascontiguousarray(scn.plan.obstacles, dtype=float).reshape(-1, d)
    out = mon._out
    out[2] = mon.track_sq
    _truth_kernel(
        rows, d, float(mon.safety), mon._obst, mon._targets, mon.target_min, mon._close, out
    )
    m = float(out[0])
    if m == m:  # at least two alive
        if m < mon.min_sep:
            mon.min_sep, mon.min_sep_t = m, t
        if k >= tail_from:
            mon.final_sep = min(mon.final_sep, m)
        if out[3] or mon.close_pairs:
            close = {(int(a), int(b)) for a, b in zip(*np.nonzero(mon._close), strict=True)}
            mon.collisions += len(close - mon.close_pairs)
            mon.close_pairs = close
    mon.min_clear = min(mon.min_clear, float(out[1]))
    if mon.first_detection_s is None and out[4] > 0:
        mon.first_detection_s = t
    alive_count = int(np.count_nonzero(rows[:, 2 * d] > 0.5))
    mon.track_sq = float(out[2])
    mon.track_count += alive_count


def _monitor(scn: Scenario, mon: Monitor, k: int, tail_from: int) -> None:
    observe(scn, mon, k, tail_from, np.array([tick_truth(v) for v in scn.vehicles]))


def _sample(scn: Scenario, rec: Recorder, k: int) -> None:
    rows = np.array([sample_truth(v, k) for v in scn.vehicles])
    record(rec, k, rows, scn.plan.n, scn.plan.dim)


def tail_start(scn: Scenario) -> int:
    """First tick of the ``final_*`` metrics' window."""
    return max(0, scn.n_ticks - int(round(scn.mission.final_window_s / scn.plan.dt)))


def run(
    scn: Scenario,
    progress: Callable[[int, float], None] | None = None,
    progress_every: int = 200,
) -> RunResult:
    """Run ``scn`` to the end; ``progress(k, wall_s)`` is called every ``progress_every`` ticks."""
    m = scn.mission
    mon = Monitor(len(scn.vehicles), len(scn.targets), m.safety_distance_m)
    rec = Recorder()
    by_id = {v.id: v for v in scn.vehicles}
    every = m.record_every
    tail_from = tail_start(scn)
    _monitor(scn, mon, 0, tail_from)
    _sample(scn, rec, 0)
    t0 = time.perf_counter()
    for k in range(scn.n_ticks):
        for vid in scn.failures.get(k, ()):
            by_id[vid].fail(k)
        for v in scn.vehicles:
            v.tick(k)
        _monitor(scn, mon, k + 1, tail_from)
        if (k + 1) % every == 0 or k + 1 == scn.n_ticks:
            _sample(scn, rec, k + 1)
        if progress is not None and (k + 1) % progress_every == 0:
            progress(k + 1, time.perf_counter() - t0)
    wall = time.perf_counter() - t0
    if progress is not None:
        progress(scn.n_ticks, wall)
    return RunResult(scn, rec, mon, wall)


__all__ = [
    "Monitor",
    "Recorder",
    "RunResult",
    "observe",
    "record",
    "run",
    "sample_truth",
    "tail_start",
    "tick_truth",
]
