"""The team plan every vehicle knows, and the mission state a decision log implies (docs/ch10-cooperative.md §4.2).

:class:`TeamPlan` is the knowledge of assumption 1-2 of §10.2.1: the initial reference states,
the reference dynamics and, for each task, the desired trajectory of every vehicle.  The
*mission state* ``M[k]`` (desired trajectory per vehicle, current ``beta`` and its ramp, pair
scaling of ``beta``, active vehicles) is a pure function of the plan and of the decisions whose
stamp is ``<= k`` (docs/ch10-cooperative.md §4.2), computed by :func:`apply_decision` in log order.

A task is a list of :class:`Action`: assign trajectories to a set of vehicles (task switch,
subset assignment), ramp ``beta`` (the spacing change of §10.3.1), scale ``beta`` inside a
subset (the investigators' ``beta_inv`` of §3.3), deactivate vehicles (vehicle lost, §1.7) or
reactivate them (a lost vehicle heard again, docs/ch10-cooperative.md §1.8: its reference state
is reset at the stamp to the state the decision carries, :func:`rejoined`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from refswarm.agents.route_task import ROUTE_TASK, apply_route
from refswarm.comms.messages import Decision
from refswarm.dynamics.team_reference import ReferenceParameters
from refswarm.dynamics.trajectories import Blend, Trajectory, log_ramp, smoothstep5

#: Pair repulsion (m/s^2) a returning vehicle's reference may start with (about twice the
#: oscillator's pull w0^2 |e| at 1 m from its desired point), see :func:`rejoin_distance`.
REJOIN_FORCE = 1.0

#: A trajectory factory: (vehicle index, payload point or None) -> trajectory.
TrajectoryFactory = Callable[[int, "np.ndarray | None"], Trajectory]


@dataclass(frozen=True)
class Action:
    """One effect of a task.

    ``vehicles`` is "all" (active vehicles), "payload" (the ids carried by the decision),
    "rest" (active vehicles not in the payload) or a tuple of vehicle ids.
    """

    vehicles: str | tuple[int, ...] = "all"
    trajectory: TrajectoryFactory | None = None
    blend_s: float = 0.0
    beta: float | None = None
    ramp_s: float = 0.0
    pair_beta_scale: float | None = None
    deactivate: bool = False
    reactivate: bool = False


@dataclass(frozen=True)
class TaskDef:
    """A task of the mission: number, name, actions; ``once_per_ref`` is the conflict guard
    of docs/ch10-cooperative.md §4.3 rule 7 (a second decision of this task for the same ``ref`` is ignored)."""

    number: int
    name: str
    actions: tuple[Action, ...]
    once_per_ref: bool = True


@dataclass(frozen=True)
class TeamPlan:
    """Everything every replica shares (docs/ch10-cooperative.md §4.5)."""

    ids: tuple[int, ...]
    dt: float
    params: ReferenceParameters
    beta0: float
    obstacles: np.ndarray
    X0: np.ndarray
    initial_trajectories: tuple[Trajectory, ...]
    tasks: dict[int, TaskDef] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "index", {v: i for i, v in enumerate(self.ids)})
        n, d = len(self.ids), self.params.dim
        if self.X0.shape != (n, 2 * d):
            raise ValueError(f"X0 must be ({n}, {2 * d}), got {self.X0.shape}")

    @property
    def n(self) -> int:
        return len(self.ids)

    @property
    def dim(self) -> int:
        return self.params.dim

    def initial_state(self) -> MissionState:
        n = self.n
        return MissionState(
            traj=list(self.initial_trajectories),
            beta_ramp=(0.0, 0.0, self.beta0, self.beta0),
            scale_ramp=None,
            scale=np.ones((n, n)),
            active=np.ones(n, dtype=bool),
            handled=frozenset(),
            dim=self.dim,
        )


class MissionState:
    """``M[k]``: what the team reference integration needs at a step (docs/ch10-cooperative.md §4.2)."""

    def __init__(self, traj, beta_ramp, scale_ramp, scale, active, handled, dim) -> None:
        self.traj: list[Trajectory] = traj
        self.beta_ramp = beta_ramp  # (start, duration, from, to)
        self.scale_ramp = scale_ramp  # None or (start, duration, S0, S1)
        self.scale = scale
        self.active = active
        self.handled = handled
        self.dim = dim
        self._refresh()

    def _refresh(self) -> None:
        groups: dict[int, tuple[Trajectory, list[int]]] = {}
        for i, tr in enumerate(self.traj):
            groups.setdefault(id(tr), (tr, []))[1].append(i)
        self._groups = [(tr, np.array(idx)) for tr, idx in groups.values()]
        a = self.active
        self.pair_mask = a[:, None] & a[None, :] & ~np.eye(a.size, dtype=bool)
        self._uniform = self.scale_ramp is None and bool(np.all(self.scale == 1.0))
        self._program = None  # the compiled form of ``traj``, encoded by the first replica

    def copy(self) -> MissionState:
        return MissionState(
            list(self.traj),
            self.beta_ramp,
            self.scale_ramp,
            self.scale.copy(),
            self.active.copy(),
            self.handled,
            self.dim,
        )

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(eta_d, deta_d, ddeta_d)`` of every vehicle at ``t``, each (n, dim)."""
        n, d = len(self.traj), self.dim
        P = np.empty((n, d))
        V = np.empty((n, d))
        A = np.empty((n, d))
        for tr, idx in self._groups:
            p, v, a = tr(t)
            P[idx] = p
            V[idx] = v
            A[idx] = a
        return P, V, A

    def beta_scalar(self, t: float) -> float:
        s, T, b0, b1 = self.beta_ramp
        return log_ramp(t, s, T, b0, b1)

    def beta(self, t: float):
        """The current ``beta``: a scalar, or a symmetric (n, n) matrix when pairs are scaled."""
        b = self.beta_scalar(t)
        if self._uniform:
            return b
        return b * self.pair_scale(t)

    def pair_scale(self, t: float) -> np.ndarray:
        if self.scale_ramp is None:
            return self.scale
        s, T, S0, S1 = self.scale_ramp
        if T <= 0 or t >= s + T:
            return S1
        if t <= s:
            return S0
        u = smoothstep5((t - s) / T)[0]
        return np.exp(np.log(S0) + (np.log(S1) - np.log(S0)) * u)


def _select(
    spec, dec: Decision, plan: TeamPlan, state: MissionState, back: bool = False
) -> list[int]:
    payload = [plan.index[v] for v in dec.vehicles if v in plan.index]
    if back:  # a reactivation acts on the payload's vehicles that are lost, and only on them
        return [i for i in payload if not state.active[i]]
    if spec == "all":
        return [i for i in range(plan.n) if state.active[i]]
    if spec == "payload":
        return [i for i in payload if state.active[i]]
    if spec == "rest":
        return [i for i in range(plan.n) if state.active[i] and i not in payload]
    return [plan.index[v] for v in spec if v in plan.index and state.active[plan.index[v]]]


def apply_decision(state: MissionState, dec: Decision, plan: TeamPlan) -> MissionState:
    """``M`` after decision ``dec`` (stamp ``t = tick * dt``); ``state`` is not modified.

    Unknown tasks and guarded repeats leave the state unchanged (every replica resolves them
    the same way, docs/ch10-cooperative.md §4.3 rule 7).  A decision carrying a waypoint route
    is the route task (:mod:`refswarm.agents.route_task`).
    """
    if dec.route is not None:
        return apply_route(state, dec, plan) if dec.task == ROUTE_TASK else state
    task = plan.tasks.get(dec.task)
    if task is None:
        return state
    guard = (dec.task, dec.ref)
    if task.once_per_ref and guard in state.handled:
        return state
    if any(a.reactivate for a in task.actions) and not any(
        not state.active[plan.index[v]] for v in dec.vehicles if v in plan.index
    ):
        return state  # "back" for a vehicle that is not lost: nothing happens
    t = dec.tick * plan.dt
    new = state.copy()
    new.handled = state.handled | {guard}
    point = None if dec.point is None else np.array(dec.point, dtype=float)
    for act in task.actions:
        sel = _select(act.vehicles, dec, plan, state, back=act.reactivate)
        if act.trajectory is not None:
            for i in sel:
                old = new.traj[i]
                if isinstance(old, Blend) and old.settled(t):
                    old = old.new
                target = act.trajectory(i, point)
                new.traj[i] = Blend(old, target, t, act.blend_s) if act.blend_s > 0 else target
        if act.beta is not None:
            new.beta_ramp = (t, act.ramp_s, state.beta_scalar(t), float(act.beta))
        if act.pair_beta_scale is not None and len(sel) > 1:
            S0 = state.pair_scale(t).copy()
            S1 = S0.copy()
            ix = np.ix_(sel, sel)
            S1[ix] = act.pair_beta_scale
            new.scale = S1
            new.scale_ramp = (t, act.ramp_s, S0, S1) if act.ramp_s > 0 else None
        if act.deactivate:
            new.active[sel] = False
            new.handled = _clear(new.handled, plan, dec, "reactivate")
        if act.reactivate:
            new.active[sel] = True
            new.handled = _clear(new.handled, plan, dec, "deactivate")
    new._refresh()
    return new


def _clear(handled: frozenset, plan: TeamPlan, dec: Decision, kind: str) -> frozenset:
    """A loss ends a vehicle's "back" and a return ends its loss: the guards of the opposite
    tasks for the payload's vehicles are lifted, so that it can be lost (and back) again."""
    opposite = {n for n, t in plan.tasks.items() if any(getattr(a, kind) for a in t.actions)}
    drop = {(n, v) for n in opposite for v in dec.vehicles}
    return handled - drop if drop & handled else handled


def rejoined(
    before: MissionState, after: MissionState, dec: Decision, plan: TeamPlan, X: np.ndarray
) -> list[tuple[int, np.ndarray]]:
    """Rows ``(index, state)`` whose reference state a decision resets at its stamp: the
    vehicles it made active again, to the state it carries (``point`` = position, velocity,
    2 dim numbers), the position moved clear of the active references ``X`` (at the stamp)
    by :func:`clear_of` (docs/ch10-cooperative.md §1.8).  Empty for every other decision."""
    if after is before or dec.point is None or len(dec.point) != 2 * plan.dim:
        return []
    back = np.flatnonzero(after.active & ~before.active)
    if back.size == 0:
        return []
    d = plan.dim
    t = dec.tick * plan.dt
    beta = after.beta_scalar(t) * after.pair_scale(t)
    out = []
    for i in back:
        x = np.array(dec.point, dtype=float)
        others = [j for j in range(plan.n) if after.active[j] and j != i]
        spacing = [rejoin_distance(plan.params.alpha, float(beta[i, j])) for j in others]
        x[:d] = clear_of(x[:d], X[others, :d], spacing)
        out.append((int(i), x))
    return out


def rejoin_distance(alpha: float, beta: float, force: float | None = None) -> float:
    """Distance at which the pair law (10.7) ``alpha/d^6 + beta/d^12`` repels with ``force``
    (default :data:`REJOIN_FORCE`): the positive root of ``F x^2 - alpha x - beta = 0``,
    ``x = d^6``.  With the defaults 0.89 m (beta 0.5; equilibrium spacing 0.95 m), 1.89 m
    (beta 2048; 2.00 m), 0.69 m (an investigator pair, beta 0.0625)."""
    f = REJOIN_FORCE if force is None else force
    x = (alpha + math.sqrt(alpha * alpha + 4.0 * f * beta)) / (2.0 * f)
    return x ** (1.0 / 6.0)


def clear_of(p: np.ndarray, others: np.ndarray, spacing, passes: int = 4) -> np.ndarray:
    """``p`` moved, if needed, to at least ``spacing[j]`` from every ``others[j]``: radially
    away from each one too close, in index order, ``passes`` times (deterministic, pure).

    A returning vehicle's reference restarts at its reported position; within the repulsive
    core of a teammate's reference (10.7) a full-strength pair force would launch both (below
    about 0.55 m RK4 at 0.01 s is not even stable, §2.4).  Its setpoint glides to the moved
    reference (§4.3 rule 4) instead."""
    p = np.array(p, dtype=float)
    for _ in range(passes):
        moved = False
        for j in range(others.shape[0]):
            e = p - others[j]
            dist = math.sqrt(float(e @ e))
            r = spacing[j]
            if dist >= r:
                continue
            u = e / dist if dist > 1e-9 else np.eye(p.size)[0]
            p = others[j] + r * u
            moved = True
        if not moved:
            break
    return p


def lead_ticks(seconds: float, dt: float) -> int:
    return int(math.ceil(seconds / dt - 1e-9))


__all__ = [
    "Action",
    "MissionState",
    "TaskDef",
    "TeamPlan",
    "apply_decision",
    "lead_ticks",
    "clear_of",
    "rejoin_distance",
    "rejoined",
]
