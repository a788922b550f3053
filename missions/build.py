"""Turn a validated mission into running objects: the team plan, the vehicles, the transport.

Semantic checks that the schema cannot express (unknown trajectory or group names, vehicle ids
that do not exist, a first task that leaves a vehicle without a trajectory, ...) raise
:class:`refswarm.missions.loader.MissionError` naming the file, line and field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import refswarm.agents.auv_kind  # noqa: F401  (registers the "auv" vehicle kind)
from refswarm.agents.decisions import AUTO_LEAD, EVENTS, DecisionMaker, EventRule, TimedRule
from refswarm.agents.plan import Action, TaskDef, TeamPlan
from refswarm.agents.replica import Replica
from refswarm.agents.vehicle import Target, Vehicle
from refswarm.agents.vehicle_kinds import POINTMASS_DEFAULTS, VEHICLE_KINDS, make_mover
from refswarm.comms.inproc import InProcTransport
from refswarm.comms.link import Cut, LinkModel, LinkParameters, LossModel, Outage, parse_loss
from refswarm.comms.messages import Codec, run_key, run_tag
from refswarm.comms.reliable import ReliableChannel
from refswarm.dynamics.team_reference import ReferenceParameters
from refswarm.dynamics.trajectories import (
    Circle,
    Hold,
    LawnMower,
    Line,
    Offset,
    Sinusoid,
    Trajectory,
    Waypoints,
)
from refswarm.missions.loader import MissionError, error_at
from refswarm.missions.schema import (
    MAX_DELAY_S,
    MAX_DURATION_S,
    LossSpec,
    Mission,
    TrajectorySpec,
)

#: Most reference-system ticks in one run (duration_s / dt_ref).
MAX_TICKS = 10_000_000
#: Vector-valued fields: each must have the mission's ``dim`` numbers.
VECTOR_FIELDS = frozenset(
    ("position", "velocity", "origin", "amplitude", "center", "point", "offset", "lane_offset")
)
VECTOR_LIST_FIELDS = frozenset(("points", "obstacles"))


class OverrideError(MissionError):
    """A command-line override that does not fit the mission (message starts with the flag)."""


#: How a vehicle process reports the mission's failure on stderr (its log, which the launcher's
#: run directory code reads back: the process may be stopped right after it).
FAILURE_PREFIX = "refswarm vehicle: mission failure: "


class VehicleFailure(RuntimeError):
    """A vehicle's simulation failed at run time (a singular controller design, a diverging
    plant): a property of the mission, reported in score.json with exit code 1."""

    def __init__(self, vehicle: int, tick: int, t_s: float, reason: str) -> None:
        super().__init__(f"vehicle {vehicle} failed at t = {t_s:g} s: {reason}")
        self.vehicle, self.tick, self.t_s, self.reason = vehicle, tick, t_s, reason
        self.announced = False

    def __reduce__(self):
        # rebuilt from its fields (a worker process's result: the default pickles only the
        # message, and unpickling then failed, which hung a multiprocessing pool)
        return (type(self), (self.vehicle, self.tick, self.t_s, self.reason))

    def announce(self) -> None:
        """Write the one-line report to stderr now (a vehicle process)."""
        import sys

        print(f"{FAILURE_PREFIX}{self}", file=sys.stderr, flush=True)
        self.announced = True


def kind_options(kind: str) -> dict:
    """The options of a vehicle kind with their default values."""
    from refswarm.agents.auv_kind import AUV_DEFAULTS
    from refswarm.agents.vehicle_kinds import QUADROTOR_DEFAULTS

    table = {"pointmass": POINTMASS_DEFAULTS, "quadrotor": QUADROTOR_DEFAULTS, "auv": AUV_DEFAULTS}
    return dict(table.get(kind, {}))


@dataclass(frozen=True)
class Overrides:
    """Command-line overrides of the mission file (DESIGN.md flags)."""

    seed: int | None = None
    delay_s: float | None = None
    jitter_s: float | None = None
    loss: float | str | None = None  # a probability or the --loss text (parse_loss)
    duration_s: float | None = None

    @classmethod
    def from_args(cls, args) -> Overrides:
        """From parsed ``--seed --delay --jitter --loss --duration`` flags."""
        return cls(
            seed=args.seed,
            delay_s=args.delay,
            jitter_s=args.jitter,
            loss=args.loss,
            duration_s=args.duration,
        )


@dataclass
class Scenario:
    """Everything a run needs, built from a mission."""

    mission: Mission
    source: str
    seed: int
    run_id: str
    plan: TeamPlan
    vehicles: list[Vehicle]
    transport: InProcTransport  # or the Zenoh transport / the launcher's traffic totals
    n_ticks: int
    failures: dict[int, list[int]]
    targets: tuple[Target, ...]
    master: int
    observer: int
    investigate_task: int | None
    codec: Codec
    timed_ticks: list[int] = field(default_factory=list)
    links: LinkModel | None = None


def _vec(v, dim: int) -> np.ndarray:
    a = np.zeros(dim)
    a[: min(dim, len(v))] = np.asarray(v[:dim], dtype=float)
    return a


class _Builder:
    def __init__(self, mission: Mission, lines: dict, source: str) -> None:
        self.m = mission
        self.lines = lines
        self.source = source
        self.dim = mission.dim

    def err(self, loc, msg: str) -> MissionError:
        return error_at(self.source, self.lines, loc, msg)

    # ------------------------------------------------------------ trajectories
    def trajectory(self, spec: TrajectorySpec, loc) -> Trajectory:
        d = self.dim

        def need(*names):
            for nm in names:
                if getattr(spec, nm) is None:
                    raise self.err(loc + (nm,), f"a {spec.type} trajectory needs '{nm}'")

        if spec.type == "line":
            need("origin", "velocity")
            return Line(_vec(spec.origin, d), _vec(spec.velocity, d))
        if spec.type == "sinusoid":
            need("origin", "velocity", "amplitude", "period")
            return Sinusoid(
                _vec(spec.origin, d),
                _vec(spec.velocity, d),
                _vec(spec.amplitude, d),
                spec.period,
                spec.phase,
            )
        if spec.type == "circle":
            need("center", "radius", "period")
            return Circle(_vec(spec.center, d), spec.radius, spec.period, spec.phase)
        if spec.type == "hold":
            need("point")
            return Hold(_vec(spec.point, d))
        if spec.type == "waypoints":
            need("points", "speed")
            if len(spec.points) < 2:
                raise self.err(loc + ("points",), "waypoints need at least two points")
            return Waypoints(np.array([_vec(p, d) for p in spec.points]), spec.speed)
        if spec.type == "lawnmower":
            need("origin", "leg_length", "lane_spacing", "speed", "legs")
            return LawnMower(
                _vec(spec.origin, d),
                spec.leg_length,
                spec.lane_spacing,
                spec.speed,
                spec.legs,
                float(spec.side),
            )
        raise self.err(loc + ("type",), f"unknown trajectory type {spec.type!r}")

    def named(self) -> dict[str, Trajectory]:
        return {
            name: self.trajectory(spec, ("trajectories", name))
            for name, spec in self.m.trajectories.items()
        }

    def select_static(self, sel, loc) -> list[int] | None:
        """Vehicle ids of a static selector, or None for payload/rest."""
        ids = [v.id for v in self.m.team.vehicles]
        if isinstance(sel, list):
            for j, v in enumerate(sel):
                if v not in ids:
                    raise self.err(loc + (j,), f"no vehicle with id {v}")
            return list(sel)
        if sel == "all":
            return ids
        if sel in ("payload", "rest"):
            return None
        if sel in self.m.team.groups:
            return list(self.m.team.groups[sel])
        raise self.err(loc, f"unknown vehicle selector {sel!r} (all, payload, rest or a group)")


def _loss(spec: LossSpec) -> LossModel:
    return LossModel(
        kind=spec.model,
        p=spec.p,
        p_gb=spec.p_gb,
        p_bg=spec.p_bg,
        loss_good=spec.loss_good,
        loss_bad=spec.loss_bad,
        burst_s=spec.burst_s,
        gap_s=spec.gap_s,
    )


def initial_positions(
    centres: np.ndarray, radius: float, min_spacing: float, seed: int
) -> np.ndarray:
    """Uniform in a disc about each vehicle's initial desired point, with a minimum pairwise
    spacing (docs/ch10-cooperative.md §2.6: "random in a neighbourhood of the initial desired position").

    Rejection sampling with ``numpy.random.default_rng([seed, 2006])`` (PCG64), vehicles in id
    order; the 3-D case samples the horizontal disc and keeps the centre's z.
    """
    rng = np.random.default_rng([seed, 2006])
    pts: list[np.ndarray] = []
    tries = 0
    n = len(centres)
    while len(pts) < n:
        centre = centres[len(pts)]
        tries += 1
        if tries > 200000:
            raise ValueError("cannot place the vehicles: spread_radius too small for min_spacing")
        r = radius * math.sqrt(rng.random())
        th = 2.0 * math.pi * rng.random()
        p = centre.copy()
        p[0] += r * math.cos(th)
        p[1] += r * math.sin(th)
        if all(np.linalg.norm(p - q) >= min_spacing for q in pts):
            pts.append(p)
    return np.array(pts)


def _vectors(obj, loc: tuple):
    """(loc, vector) of every vector-valued field under a model (for the ``dim`` check)."""
    from pydantic import BaseModel

    if isinstance(obj, BaseModel):
        for name in type(obj).model_fields:
            val = getattr(obj, name)
            key = "from" if name == "from_" else name
            if val is None:
                continue
            if name in VECTOR_FIELDS and isinstance(val, list):
                yield loc + (key,), val
            elif name in VECTOR_LIST_FIELDS and isinstance(val, list):
                for j, vec in enumerate(val):
                    yield loc + (key, j), vec
            else:
                yield from _vectors(val, loc + (key,))
    elif isinstance(obj, list):
        for j, item in enumerate(obj):
            yield from _vectors(item, loc + (j,))
    elif isinstance(obj, dict):
        for k, item in obj.items():
            yield from _vectors(item, loc + (k,))


def worst_link(mission: Mission, ov: Overrides) -> tuple[float, float]:
    """The largest (delay, jitter) of any link, with the command-line overrides."""
    L = mission.link
    delays = [L.delay_s] + [o.delay_s for o in L.links if o.delay_s is not None]
    jitters = [L.jitter_s] + [o.jitter_s for o in L.links if o.jitter_s is not None]
    delay = max(delays) if ov.delay_s is None else float(ov.delay_s)
    jitter = max(jitters) if ov.jitter_s is None else float(ov.jitter_s)
    return delay, jitter


def validate(
    mission: Mission,
    lines: dict,
    source: str,
    ov: Overrides | None = None,
    criteria: bool = True,
) -> None:
    """Cross-field rules the schema cannot express, checked by ``check`` and ``run`` alike
    before anything is built; raises :class:`MissionError` (or :class:`OverrideError`)."""
    ov = ov or Overrides()
    m = mission
    b = _Builder(m, lines, source)
    loss = ov.loss
    if isinstance(loss, str):  # the --loss text: P, ge:... or gm:... (parse_loss)
        try:
            parse_loss(loss)
        except ValueError as exc:
            raise OverrideError(f"--loss {loss}: {exc}") from None
        loss = None
    for flag, val, lo, hi in (
        ("--seed", ov.seed, 0, 2**63 - 1),
        ("--delay", ov.delay_s, 0.0, MAX_DELAY_S),
        ("--jitter", ov.jitter_s, 0.0, MAX_DELAY_S),
        ("--loss", loss, 0.0, 1.0),
        ("--duration", ov.duration_s, 0.0, MAX_DURATION_S),
    ):
        if val is not None and not (math.isfinite(val) and lo <= val <= hi):
            raise OverrideError(f"{flag} {val}: must be a number in [{lo:g}, {hi:g}]")
    # time: the file is consistent on its own, and with the --duration override
    dt = m.dt_ref
    if m.duration_s < dt:
        raise b.err(("dt_ref",), f"dt_ref {dt:g} s is longer than duration_s ({m.duration_s:g} s)")
    if m.duration_s / dt > MAX_TICKS:
        raise b.err(
            ("duration_s",),
            f"duration_s {m.duration_s:g} s / dt_ref {dt:g} s is more than {MAX_TICKS} steps",
        )
    if ov.duration_s is not None:
        if ov.duration_s < dt:
            raise OverrideError(
                f"--duration {ov.duration_s:g}: shorter than one reference step "
                f"(dt_ref = {dt:g} s in {source})"
            )
        if ov.duration_s / dt > MAX_TICKS:
            raise OverrideError(
                f"--duration {ov.duration_s:g}: more than {MAX_TICKS} steps of dt_ref {dt:g} s"
            )
    # vectors of the mission's dimension
    for loc, vec in _vectors(m, ()):
        if len(vec) != m.dim:
            raise b.err(loc, f"{len(vec)} numbers in a {m.dim}-D mission (dim: {m.dim})")
    # the team
    ids = [v.id for v in m.team.vehicles]
    seen: set[int] = set()
    for j, v in enumerate(m.team.vehicles):
        if v.id in seen:
            raise b.err(("team", "vehicles", j, "id"), f"duplicate vehicle id {v.id}")
        seen.add(v.id)
    known = sorted(VEHICLE_KINDS)
    if m.team.kind not in VEHICLE_KINDS:
        raise b.err(("team", "kind"), f"unknown vehicle kind {m.team.kind!r}; known: {known}")
    for j, v in enumerate(m.team.vehicles):
        if v.kind is not None and v.kind not in VEHICLE_KINDS:
            raise b.err(
                ("team", "vehicles", j, "kind"), f"unknown vehicle kind {v.kind!r}; known: {known}"
            )
    masters = [j for j, v in enumerate(m.team.vehicles) if v.role == "master"]
    if len(masters) > 1:
        raise b.err(
            ("team", "vehicles", masters[1], "role"),
            f"a second master (vehicle {m.team.vehicles[masters[0]].id} is already master)",
        )
    dm = m.decision_making.master
    if dm is not None and masters and m.team.vehicles[masters[0]].id != dm:
        raise b.err(
            ("decision_making", "master"),
            f"master {dm} but vehicle {m.team.vehicles[masters[0]].id} has role master",
        )
    for j, t in enumerate(m.targets):
        if t.investigators > len(ids):
            raise b.err(
                ("targets", j, "investigators"),
                f"{t.investigators} investigators in a team of {len(ids)}",
            )
    # history long enough to replay the latest decision
    delay, jitter = worst_link(m, ov)
    need = delay + jitter + m.link.retry_s
    if m.history_s <= need:
        flags = " (with --delay/--jitter)" if ov.delay_s is not None or ov.jitter_s else ""
        msg = (
            f"history_s {m.history_s:g} s must exceed the worst link delay + jitter "
            f"({delay + jitter:g} s){flags} plus the first re-broadcast (link.retry_s "
            f"{m.link.retry_s:g} s), or late decisions cannot be replayed"
        )
        if flags:
            raise OverrideError(msg)
        raise b.err(("history_s",), msg)
    # criteria: metric names and syntax (``criteria=False`` in a vehicle process: it never
    # scores, and imports no scoring code)
    if criteria:
        from refswarm.missions.scoring import check_criterion

        for name, text in m.criteria.items():
            problem = check_criterion(name, text)
            if problem:
                raise b.err(("criteria", name), problem)
    # explicit start positions: not inside an obstacle, not on top of each other
    d_safe = m.safety_distance_m
    placed = [(j, v) for j, v in enumerate(m.team.vehicles) if v.position is not None]
    obst = [np.asarray(o, float) for o in m.obstacles]
    for j, v in placed:
        p = np.asarray(v.position, float)
        for oi, o in enumerate(obst):
            dist = float(np.linalg.norm(p - o))
            if dist < d_safe:
                raise b.err(
                    ("team", "vehicles", j, "position"),
                    f"vehicle {v.id} starts {dist:.3g} m from obstacle {oi} (obstacles[{oi}]), "
                    f"closer than safety_distance_m {d_safe:g}",
                )
    for a in range(len(placed)):
        for c in range(a):
            (ja, va), (_, vc) = placed[a], placed[c]
            dist = float(np.linalg.norm(np.subtract(va.position, vc.position)))
            if dist < d_safe:
                raise b.err(
                    ("team", "vehicles", ja, "position"),
                    f"vehicle {va.id} starts {dist:.3g} m from vehicle {vc.id}, closer than "
                    f"safety_distance_m {d_safe:g}",
                )


def _check_start(b: _Builder, X0: np.ndarray, ids, obstacles: np.ndarray, random_ids) -> None:
    """Random start positions: not inside an obstacle, not on top of another vehicle."""
    d = b.dim
    d_safe = b.m.safety_distance_m
    for i, vid in enumerate(ids):
        if vid not in random_ids:
            continue
        p = X0[i, :d]
        for oi in range(obstacles.shape[0]):
            dist = float(np.linalg.norm(p - obstacles[oi]))
            if dist < d_safe:
                raise b.err(
                    ("team", "initial"),
                    f"vehicle {vid}'s random start is {dist:.3g} m from obstacle {oi}, closer "
                    f"than safety_distance_m {d_safe:g} (move the obstacle or the start)",
                )
        for jj, other in enumerate(ids):
            if other != vid and (other not in random_ids or jj < i):
                dist = float(np.linalg.norm(p - X0[jj, :d]))
                if dist < d_safe:
                    raise b.err(
                        ("team", "initial"),
                        f"vehicle {vid}'s random start is {dist:.3g} m from vehicle {other}, "
                        f"closer than safety_distance_m {d_safe:g}",
                    )


def guard(vehicle: Vehicle, dt: float, announce: bool = False) -> Vehicle:
    """Make ``vehicle.tick`` raise :class:`VehicleFailure` (which vehicle, when, why) when its
    simulation fails or its state stops being finite (a diverging plant); ``announce``: also
    report it on stderr at once (:meth:`VehicleFailure.announce`).

    The guard is a method bound to the vehicle, so that a deep copy (the vehicle process's
    checkpoint, restored on a rollback) is guarded as itself, not through the original."""
    import types

    step = type(vehicle).tick
    limit = 1e9  # m: far outside any mission (coordinates are at most 1e6 m)

    def tick(self: Vehicle, k: int) -> None:
        try:
            step(self, k)
            p = self.mover.position()
        except (ArithmeticError, ValueError, RuntimeError, np.linalg.LinAlgError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else ""
            if len(reason) > 160:
                reason = reason[:157] + "..."
            failure = VehicleFailure(self.id, k, k * dt, f"{type(exc).__name__}: {reason}")
            if announce:
                failure.announce()
            raise failure from exc
        total = sum(map(abs, p.tolist()))
        if not total < limit:  # also NaN
            failure = VehicleFailure(
                self.id,
                k,
                (k + 1) * dt,
                f"its state diverged (position {np.array2string(p, precision=3)})",
            )
            if announce:
                failure.announce()
            raise failure

    vehicle.tick = types.MethodType(tick, vehicle)
    return vehicle


def spacing_m(alpha: float, beta: float) -> float:
    """Zero-force distance of the pair force (10.7): ``(beta / |alpha|)^(1/6)``."""
    return (beta / abs(alpha)) ** (1.0 / 6.0)


def compute_estimate_s(n: int, dt_ref: float) -> float:
    """Rough wall-clock seconds per simulated second of an ``n``-vehicle in-process run:
    every vehicle integrates all ``n`` references, a*n + b*n^2 per 0.01 s step, fitted to
    ideal-vehicle teams of 16 and 64 on a 2-core machine (benchmarks/bad_input.py)."""
    return (0.062 * n + 9.6e-4 * n * n) * (0.01 / dt_ref)


def _sweep_s(spec) -> float | None:
    """Time to the end of a waypoint or lawnmower sweep, s (None for other trajectories)."""
    if spec.type == "lawnmower":
        return (spec.legs * spec.leg_length + (spec.legs - 1) * spec.lane_spacing) / spec.speed
    if spec.type == "waypoints":
        pts = np.asarray(spec.points, float)
        return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))) / spec.speed
    return None


def advice(mission: Mission, ov: Overrides | None = None) -> tuple[list[str], list[str]]:
    """What ``refswarm check`` tells about a valid mission: (facts, warnings)."""
    ov = ov or Overrides()
    m = mission
    r = m.reference
    facts = [f"reference spacing (beta/|alpha|)^(1/6) = {spacing_m(r.alpha, r.beta):.3g} m"]
    for ti, task in enumerate(m.tasks):
        for ai, act in enumerate(task.actions):
            if act.beta is not None:
                facts.append(
                    f"tasks[{ti}].actions[{ai}] ({task.name}): beta {act.beta:g} gives "
                    f"{spacing_m(r.alpha, act.beta):.3g} m"
                )
    warnings = []
    duration = m.duration_s if ov.duration_s is None else ov.duration_s
    n = len(m.team.vehicles)
    est = compute_estimate_s(n, m.dt_ref)
    if est > 1.0:
        warnings.append(
            f"a team of {n} vehicles needs about {est:.2g} s of computing per simulated "
            f"second (estimate): it cannot run in real time (--realtime, --mavlink), and the "
            f"run takes about {est * duration:.0f} s"
        )
    sweeps = [(f"trajectories.{k}", t) for k, t in m.trajectories.items()]
    for ti, task in enumerate(m.tasks):
        for ai, act in enumerate(task.actions):
            if isinstance(act.trajectory, TrajectorySpec):
                sweeps.append((f"tasks[{ti}].actions[{ai}].trajectory", act.trajectory))
    for where, spec in sweeps:
        t_end = _sweep_s(spec)
        if t_end is not None and t_end > duration:
            warnings.append(
                f"{where}: the {spec.type} sweep takes {t_end:.4g} s, longer than the "
                f"duration ({duration:g} s)"
            )
    return facts, warnings


def build(
    mission: Mission,
    lines: dict,
    source: str,
    ov: Overrides | None = None,
    *,
    only: set[int] | frozenset[int] | None = None,
    transport=None,
    key: bytes | None = None,
) -> Scenario:
    """Build the scenario of ``mission`` (see :class:`Overrides` for command-line changes).

    A vehicle process builds only its own vehicle (``only={id}``) on its Zenoh transport
    (``transport``, anything with ``open_endpoint(id)`` and ``stats``) with the run's secret
    HMAC ``key``; the process launcher builds no vehicle at all (``only=set()``).  By default
    every vehicle is built on a fresh :class:`InProcTransport`.
    """
    ov = ov or Overrides()
    m = mission
    validate(m, lines, source, ov, criteria=not only)  # only: a vehicle process's vehicles
    b = _Builder(m, lines, source)
    d = m.dim
    seed = m.seed if ov.seed is None else int(ov.seed)
    dt = m.dt_ref
    duration = m.duration_s if ov.duration_s is None else float(ov.duration_s)
    n_ticks = int(round(duration / dt))
    vehicles = sorted(m.team.vehicles, key=lambda v: v.id)
    ids = tuple(v.id for v in vehicles)
    if len(set(ids)) != len(ids):
        dup = [i for i, v in enumerate(m.team.vehicles) if ids.count(v.id) > 1][-1]
        raise b.err(("team", "vehicles", dup, "id"), "duplicate vehicle id")
    spec_index = {v.id: i for i, v in enumerate(m.team.vehicles)}
    for g, members in m.team.groups.items():
        for j, v in enumerate(members):
            if v not in ids:
                raise b.err(("team", "groups", g, j), f"no vehicle with id {v}")
    n = len(ids)
    index = {v: i for i, v in enumerate(ids)}
    named = b.named()

    # ---- tasks
    static_traj: dict[int, dict[int, Trajectory]] = {}  # task -> vehicle index -> trajectory
    tasks: dict[int, TaskDef] = {}
    numbers = [t.number for t in m.tasks]
    for ti, task in enumerate(m.tasks):
        if numbers.count(task.number) > 1:
            raise b.err(("tasks", ti, "number"), f"duplicate task number {task.number}")
    task_loc = {t.number: ti for ti, t in enumerate(m.tasks)}

    def factory_for(ti: int, ai: int, act, sel_ids: list[int] | None):
        loc = ("tasks", ti, "actions", ai)
        tr = act.trajectory
        if tr is None:
            return None
        offsets: dict[int, np.ndarray] = {}
        if act.lane_offset is not None:
            if sel_ids is None:
                raise b.err(loc + ("lane_offset",), "lane_offset needs a static vehicle selection")
            for j, v in enumerate(sel_ids):
                offsets[index[v]] = j * _vec(act.lane_offset, d)
        const = _vec(act.offset, d) if act.offset is not None else None
        cache: dict[int, Trajectory] = {}

        def wrap(i: int, base: Trajectory) -> Trajectory:
            off = offsets.get(i)
            if const is not None:
                off = const if off is None else off + const
            if off is None or not np.any(off):
                return base
            if i not in cache:
                cache[i] = Offset(base, off)
            return cache[i]

        if isinstance(tr, TrajectorySpec):
            base = b.trajectory(tr, loc + ("trajectory",))
            return lambda i, point: wrap(i, base)
        if tr == "payload":

            def hold(i, point):
                if point is None:
                    raise ValueError("a 'payload' trajectory needs a decision with a point")
                return wrap(i, Hold(_vec(point, d)))

            return hold
        if tr.startswith("task:"):
            try:
                other = int(tr[5:])
            except ValueError:
                raise b.err(loc + ("trajectory",), f"bad task reference {tr!r}") from None
            if other not in task_loc:
                raise b.err(loc + ("trajectory",), f"no task number {other}")

            def from_task(i, point):
                got = static_traj.get(other, {}).get(i)
                if got is None:
                    raise ValueError(f"task {other} gives vehicle {ids[i]} no trajectory")
                return wrap(i, got)

            return from_task
        if tr not in named:
            raise b.err(loc + ("trajectory",), f"unknown trajectory {tr!r}; known: {sorted(named)}")
        base = named[tr]
        return lambda i, point: wrap(i, base)

    for ti, task in enumerate(m.tasks):
        actions = []
        static_traj[task.number] = {}
        for ai, act in enumerate(task.actions):
            sel_ids = b.select_static(act.vehicles, ("tasks", ti, "actions", ai, "vehicles"))
            fac = factory_for(ti, ai, act, sel_ids)
            if (
                fac is not None
                and sel_ids is not None
                and not (isinstance(act.trajectory, str) and act.trajectory == "payload")
            ):
                if not (isinstance(act.trajectory, str) and act.trajectory.startswith("task:")):
                    for v in sel_ids:
                        static_traj[task.number][index[v]] = fac(index[v], None)
            sel = act.vehicles
            if isinstance(sel, str) and sel not in ("all", "payload", "rest"):
                sel = tuple(sel_ids)
            elif isinstance(sel, list):
                sel = tuple(sel)
            actions.append(
                Action(
                    vehicles=sel,
                    trajectory=fac,
                    blend_s=act.blend_s,
                    beta=act.beta,
                    ramp_s=act.ramp_s,
                    pair_beta_scale=act.pair_beta_scale,
                    deactivate=act.deactivate,
                    reactivate=act.reactivate,
                )
            )
        tasks[task.number] = TaskDef(task.number, task.name, tuple(actions), task.once_per_ref)
    first = m.tasks[0]
    init = static_traj[first.number]
    for v in ids:
        if index[v] not in init:
            raise b.err(
                ("tasks", 0, "actions"),
                f"the first task ({first.name}) must give every vehicle a trajectory; "
                f"vehicle {v} has none",
            )
    initial_traj = tuple(init[i] for i in range(n))

    # ---- initial reference states
    X0 = np.zeros((n, 2 * d))
    random_ids = [v.id for v in vehicles if v.position is None]
    if random_ids:
        centres = np.array([initial_traj[index[v]](0.0)[0] for v in random_ids])
        try:
            pts = initial_positions(
                centres,
                m.team.initial.spread_radius,
                m.team.initial.min_spacing,
                seed,
            )
        except ValueError as exc:
            raise b.err(("team", "initial"), str(exc)) from None
        rand = dict(zip(random_ids, pts, strict=True))
    for v in vehicles:
        i = index[v.id]
        pd0, vd0, _ = initial_traj[i](0.0)
        X0[i, :d] = _vec(v.position, d) if v.position is not None else rand[v.id]
        X0[i, d:] = _vec(v.velocity, d) if v.velocity is not None else vd0

    r = m.reference
    if r.speed_max is not None and r.accel_max is None:
        raise b.err(("reference", "speed_max"), "speed_max needs accel_max")
    params = ReferenceParameters(
        zeta=np.full(n, r.zeta),
        omega0=np.full(n, r.omega0),
        alpha=r.alpha,
        gamma=r.gamma,
        r_cut=r.r_cut,
        r_obstacle=r.r_obstacle,
        dim=d,
        accel_max=r.accel_max,
        speed_max=r.speed_max,
        closing_damping=r.closing_damping,
        r_damping=r.r_damping,
        obstacle_damping=r.obstacle_damping,
        r_obstacle_damping=r.r_obstacle_damping,
    )
    obstacles = np.array([_vec(o, d) for o in m.obstacles]).reshape(-1, d)
    _check_start(b, X0, ids, obstacles, set(random_ids))
    plan = TeamPlan(ids, dt, params, r.beta, obstacles, X0, initial_traj, tasks)

    # ---- decisions
    masters = [v.id for v in vehicles if v.role == "master"]
    master = m.decision_making.master or (masters[0] if masters else ids[0])
    if master not in ids:
        raise b.err(("decision_making", "master"), f"no vehicle with id {master}")
    timed: list[TimedRule] = []
    rules: list[EventRule] = []
    investigate_task = None
    for ri, rule in enumerate(m.rules):
        loc = ("rules", ri)
        if rule.task not in tasks:
            raise b.err(loc + ("task",), f"no task number {rule.task}")
        if (rule.at_s is None) == (rule.on is None):
            raise b.err(loc, "a rule needs exactly one of 'at_s' or 'on'")
        for j, v in enumerate(rule.vehicles):
            if v not in ids:
                raise b.err(loc + ("vehicles", j), f"no vehicle with id {v}")
        lead = AUTO_LEAD if rule.lead_s == "auto" else int(math.ceil(rule.lead_s / dt - 1e-9))
        if rule.at_s is not None:
            issuer = rule.issuer or master
            if issuer not in ids:
                raise b.err(loc + ("issuer",), f"no vehicle with id {issuer}")
            timed.append(
                TimedRule(
                    int(round(rule.at_s / dt)),
                    rule.task,
                    issuer,
                    tuple(rule.vehicles),
                    lead_ticks=lead,
                )
            )
        else:
            if rule.on == "target_detected":
                investigate_task = rule.task
            rules.append(EventRule(EVENTS[rule.on], rule.task, rule.select, lead))

    # ---- link
    L = m.link

    def link_params(delay, jitter, loss) -> LinkParameters:
        if ov.delay_s is not None:
            delay = ov.delay_s
        if ov.jitter_s is not None:
            jitter = ov.jitter_s
        lm = _loss(loss)
        if ov.loss is not None:
            lm = parse_loss(str(ov.loss))
        return LinkParameters(delay, jitter, lm)

    default = link_params(L.delay_s, L.jitter_s, L.loss)
    overrides = {}
    for li, o in enumerate(L.links):
        for key, vals in (("from", o.from_), ("to", o.to)):
            for j, v in enumerate(vals):
                if v not in ids:
                    raise b.err(("link", "links", li, key, j), f"no vehicle with id {v}")
        lp = link_params(
            L.delay_s if o.delay_s is None else o.delay_s,
            L.jitter_s if o.jitter_s is None else o.jitter_s,
            L.loss if o.loss is None else o.loss,
        )
        for s in o.from_:
            for t in o.to:
                if s != t:
                    overrides[(s, t)] = lp
    cuts = []
    for pi, pt in enumerate(L.partitions):
        for side in ("a", "b"):
            for j, v in enumerate(getattr(pt, side)):
                if v not in ids:
                    raise b.err(("link", "partitions", pi, side, j), f"no vehicle with id {v}")
        if pt.to_s <= pt.from_s:
            raise b.err(("link", "partitions", pi, "to_s"), "to_s must be after from_s")
        cuts.append(Cut(pt.from_s, pt.to_s, frozenset(pt.a), frozenset(pt.b), pt.one_way))
    outages = []
    for oi, o in enumerate(L.outages):
        if o.vehicle not in ids:
            raise b.err(("link", "outages", oi, "vehicle"), f"no vehicle with id {o.vehicle}")
        if o.to_s <= o.from_s:
            raise b.err(("link", "outages", oi, "to_s"), "to_s must be after from_s")
        outages.append(Outage(o.vehicle, o.from_s, o.to_s))
    links = LinkModel(default, seed, dt, overrides, tuple(cuts), tuple(outages), L.lease_s)
    if transport is None:
        transport = InProcTransport(links)
    elif hasattr(transport, "attach_links"):
        transport.attach_links(links)
    run_id = f"{m.name}-s{seed}"
    codec = Codec(key if key is not None else run_key(run_id, seed), run_tag(run_id))

    # ---- targets, failures
    targets = tuple(
        Target(j, _vec(t.position, d), t.detection_radius, t.identification_radius)
        for j, t in enumerate(m.targets)
    )
    if targets and investigate_task is None:
        pass  # targets may be there only to be sensed
    failures: dict[int, list[int]] = {}
    for fi, f in enumerate(m.failures):
        if f.vehicle not in ids:
            raise b.err(("failures", fi, "vehicle"), f"no vehicle with id {f.vehicle}")
        failures.setdefault(int(round(f.at_s / dt)), []).append(f.vehicle)

    # ---- vehicles
    H = int(math.ceil(m.history_s / dt))
    team_vehicles: list[Vehicle] = []
    for v in vehicles:
        if only is not None and v.id not in only:
            continue
        i = index[v.id]
        loc = ("team", "vehicles", spec_index[v.id])
        kind = v.kind or m.team.kind
        if kind not in VEHICLE_KINDS:
            raise b.err(
                loc + ("kind",), f"unknown vehicle kind {kind!r}; known: {sorted(VEHICLE_KINDS)}"
            )
        options = dict(m.team.options)
        options.update(v.options or {})
        pert = m.team.perturbation if v.perturbation is None else v.perturbation
        if kind == "pointmass" and pert > 0:
            rng = np.random.default_rng([seed, v.id, 77])
            u = rng.uniform(-pert, pert, 3)
            for j, key in enumerate(("mass", "drag_linear", "drag_quadratic")):
                nominal = float(options.get(key, POINTMASS_DEFAULTS[key]))
                options.setdefault("true_" + key, nominal * (1.0 + u[j]))
        if kind == "quadrotor" and pert > 0:
            rng = np.random.default_rng([seed, v.id, 78])
            u = rng.uniform(-pert, pert, 2)
            options.setdefault("true_mass_factor", 1.0 + u[0])
            options.setdefault("true_inertia_factor", 1.0 + u[1])
        try:
            mover = make_mover(kind, d, X0[i, :d], X0[i, d:], options)
        except (ValueError, TypeError, ArithmeticError, np.linalg.LinAlgError) as exc:
            where = loc + ("options",) if v.options else ("team", "options")
            raise b.err(where, str(exc).splitlines()[0]) from None
        replica = Replica(plan, H)
        replica.investigate_task = investigate_task
        ep = transport.open_endpoint(v.id)
        channel = ReliableChannel(
            ep,
            codec,
            set(ids),
            dt,
            first_retry_s=L.retry_s,
            max_interval_s=L.max_retry_interval_s,
            give_up_s=m.history_s,
            reack_s=L.reack_s,
            copy_interval_s=L.copy_interval_s,
            lead_miss=m.decision_making.lead_miss,
            lead_miss_per=m.decision_making.lead_miss_per,
        )
        decider = DecisionMaker(
            v.id,
            m.decision_making.mode,
            master,
            tuple(timed),  # all: a successor takes over a lost issuer's rules
            tuple(rules),
            lead_max=int(math.ceil(m.decision_making.lead_max_s / dt - 1e-9)),
        )
        team_vehicles.append(
            guard(
                Vehicle(
                    v.id,
                    replica,
                    channel,
                    decider,
                    mover,
                    targets,
                    blend_omega=m.blend_omega,
                    checksum_period=int(round(m.checksum_period_s / dt)),
                    ignore_stamps=m.ablation_ignore_stamps,
                ),
                dt,
                announce=only is not None,  # a vehicle process
            )
        )
    observer = m.observer or master
    if observer not in ids:
        raise b.err(("observer",), f"no vehicle with id {observer}")
    return Scenario(
        mission=m,
        source=source,
        seed=seed,
        run_id=run_id,
        plan=plan,
        vehicles=team_vehicles,
        transport=transport,
        n_ticks=n_ticks,
        failures=failures,
        targets=targets,
        master=master,
        observer=observer,
        investigate_task=investigate_task,
        codec=codec,
        timed_ticks=sorted(t.tick for t in timed),
        links=links,
    )


__all__ = [
    "FAILURE_PREFIX",
    "MAX_TICKS",
    "advice",
    "compute_estimate_s",
    "spacing_m",
    "OverrideError",
    "Overrides",
    "Scenario",
    "VehicleFailure",
    "build",
    "guard",
    "initial_positions",
    "kind_options",
    "validate",
    "worst_link",
]
