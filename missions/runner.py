"""Lockstep run of a mission with every vehicle in one process (in-process transport).

Each tick ``k``: scheduled failures, then every live vehicle's :meth:`Vehicle.tick` in id
order (messages arrive at least one tick after they are sent, so the order does not matter),
then the ground-truth monitor (separation, clearance, target distances, tracking error, at
every tick) and, every ``record_every`` ticks, the recorder.  Vehicles never read the
monitor or the recorder (they are the ``truth/<id>`` side of DESIGN.md).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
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
            v.replica.state.desired(t)[0][v.i],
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


def observe(scn: Scenario, mon: Monitor, k: int, tail_from: int, rows: np.ndarray) -> None:
    """Update the monitor with the :func:`tick_truth` rows of every vehicle at tick ``k``."""
    d = scn.plan.dim
    pos = rows[:, :d]
    sp = rows[:, d : 2 * d]
    alive = rows[:, 2 * d] > 0.5
    t = k * scn.plan.dt
    if alive.sum() >= 2:
        P = pos[alive]
        diff = P[:, None, :] - P[None, :, :]
        dist = np.sqrt(np.sum(diff * diff, axis=-1))
        np.fill_diagonal(dist, np.inf)
        m = float(dist.min())
        if m < mon.min_sep:
            mon.min_sep, mon.min_sep_t = m, t
        if k >= tail_from:
            mon.final_sep = min(mon.final_sep, m)
        idx = np.flatnonzero(alive)
        close = {
            (int(idx[a]), int(idx[b]))
            for a, b in zip(*np.nonzero(dist < mon.safety), strict=True)
            if a < b
        }
        mon.collisions += len(close - mon.close_pairs)
        mon.close_pairs = close
    obst = scn.plan.obstacles
    if obst.shape[0]:
        dd = np.sqrt(np.sum((pos[alive][:, None, :] - obst[None, :, :]) ** 2, axis=-1))
        if dd.size:
            mon.min_clear = min(mon.min_clear, float(dd.min()))
    for tg in scn.targets:
        dist = np.linalg.norm(pos - tg.position[None, : pos.shape[1]], axis=1)
        mon.target_min[tg.index] = np.minimum(mon.target_min[tg.index], dist)
    if mon.first_detection_s is None and np.any(rows[:, 2 * d + 1] > 0):
        mon.first_detection_s = t
    for j in np.flatnonzero(alive):
        e = pos[j] - sp[j]
        mon.track_sq += float(e @ e)
        mon.track_count += 1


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
