"""Mission-file schema (pydantic v2), exported as JSON Schema by ``refswarm schema``.

A mission names the duration and time step, the seed, the team (id, kind, role, initial state,
true-parameter perturbation), the reference parameters (10.3), (10.7), (10.8), obstacles,
targets, named desired trajectories, tasks (trajectory assignments, parameter changes, subset
assignments, vehicle loss), decision rules (at a time, on an event), the link (delay, jitter,
loss, per link), scheduled failures and the pass criteria over the score metrics.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

Vec = Annotated[list[float], Field(min_length=2, max_length=3)]


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ReferenceSpec(_M):
    """Reference-system parameters: (10.3) and the spec's validated proposals (§2.6)."""

    zeta: float = Field(0.9, gt=0, description="damping (10.3)")
    omega0: float = Field(0.7, gt=0, description="natural frequency, rad/s (10.3)")
    alpha: float = Field(-0.5, description="d^-6 coefficient of (10.7), m^7/s^2")
    beta: float = Field(0.5, gt=0, description="d^-12 coefficient of (10.7), m^13/s^2")
    gamma: float = Field(8.0, ge=0, description="obstacle coefficient of (10.8), m^3/s^2")
    r_cut: float = Field(6.0, gt=0, description="collision cut-off (force-shifted), m")
    r_obstacle: float = Field(4.0, gt=0, description="obstacle activation radius, m")
    accel_max: float | None = Field(
        None,
        gt=0,
        description="EXTENSION: smooth isotropic limit of every reference acceleration, m/s^2 "
        "(refswarm.dynamics.team_reference.limit_acceleration); choose it below what the vehicles can "
        "do, e.g. (thrust - drag at cruise) / heaviest mass with a margin for the controller; "
        "null (default): unlimited, the dissertation's reference",
    )
    speed_max: float | None = Field(
        None,
        gt=0,
        description="EXTENSION: soft speed limit of the references, m/s (a governor inside the "
        "acceleration limit; needs accel_max); null: none",
    )
    closing_damping: float = Field(
        0.0,
        ge=0,
        description="EXTENSION: anticipatory pair term, 1/s: references closing on each other "
        "within r_damping are pushed apart in proportion to the closing speed "
        "(refswarm.dynamics.team_reference.closing_damping_force); needed with a low accel_max when "
        "groups cross head-on; 0 (default): off, the dissertation's (10.7) only",
    )
    r_damping: float = Field(5.0, gt=0, description="range of closing_damping, m")


class VehicleSpec(_M):
    id: int = Field(ge=1, le=255)
    kind: str | None = Field(None, description="vehicle kind (ideal, pointmass, ...)")
    role: Literal["master", "slave", "member"] = "member"
    position: Vec | None = Field(None, description="initial reference position (else random)")
    velocity: Vec | None = None
    options: dict[str, float | int | None] | None = None
    perturbation: float | None = Field(
        None,
        ge=0,
        lt=1,
        description="relative error of the true parameters vs nominal (pointmass: mass, drags; quadrotor: mass, inertias)",
    )


class InitialSpec(_M):
    """Random initial reference positions (spec §2.6): a disc about the first desired point."""

    spread_radius: float = Field(3.0, ge=0)
    min_spacing: float = Field(1.0, ge=0)


class TeamSpec(_M):
    vehicles: list[VehicleSpec] = Field(min_length=1)
    groups: dict[str, list[int]] = Field(default_factory=dict)
    kind: str = "ideal"
    options: dict[str, float | int | None] = Field(default_factory=dict)
    perturbation: float = Field(0.0, ge=0, lt=1)
    initial: InitialSpec = InitialSpec()


class TrajectorySpec(_M):
    """A desired trajectory (dynamics/trajectories.py)."""

    type: Literal["line", "sinusoid", "circle", "hold", "waypoints", "lawnmower"]
    origin: Vec | None = None
    velocity: Vec | None = None
    amplitude: Vec | None = None
    period: float | None = Field(None, gt=0)
    phase: float = 0.0
    center: Vec | None = None
    radius: float | None = Field(None, gt=0)
    point: Vec | None = None
    points: list[Vec] | None = None
    speed: float | None = Field(None, gt=0)
    leg_length: float | None = Field(None, gt=0)
    lane_spacing: float | None = Field(None, gt=0)
    legs: int | None = Field(None, ge=1)
    side: Literal[-1, 1] = 1


class ActionSpec(_M):
    vehicles: str | list[int] = Field(
        "all", description="all | payload | rest | a group name | a list of ids"
    )
    trajectory: str | TrajectorySpec | None = Field(
        None,
        description="a named trajectory, an inline one, 'payload' (hold at the decision's "
        "point) or 'task:N' (the vehicle's trajectory in task N)",
    )
    offset: Vec | None = Field(None, description="added to the trajectory")
    lane_offset: Vec | None = Field(
        None, description="the j-th selected vehicle gets j * lane_offset added"
    )
    blend_s: float = Field(0.0, ge=0, description="quintic blend duration (C^2)")
    beta: float | None = Field(None, gt=0, description="new beta of (10.7), ramped")
    ramp_s: float = Field(0.0, ge=0, description="log-smoothstep ramp of beta (spec §3.1)")
    pair_beta_scale: float | None = Field(None, gt=0, description="beta factor inside the set")
    deactivate: bool = Field(False, description="drop the vehicles (vehicle lost, §1.7)")


class TaskSpec(_M):
    number: int = Field(ge=1, le=255)
    name: str
    actions: list[ActionSpec] = Field(default_factory=list)
    once_per_ref: bool = True


class RuleSpec(_M):
    """A decision rule: ``at_s`` (timed, by ``issuer``) or ``on`` an event."""

    task: int = Field(ge=1, le=255)
    at_s: float | None = Field(None, ge=0)
    issuer: int | None = None
    on: Literal["target_detected", "target_reached", "vehicle_lost"] | None = None
    select: int = Field(0, ge=0, description="send the N vehicles closest to the point")
    vehicles: list[int] = Field(default_factory=list)
    lead_s: Annotated[float, Field(ge=0)] | Literal["auto"] = Field(
        0.0,
        description="stamp the decision this far in the future (s), or 'auto': the lead the "
        "issuer measures from its acknowledgements (one-way latency + the early copies the "
        "measured loss needs), at most decision_making.lead_max_s (docs/reliable-delivery.md)",
    )


class DecisionSpec(_M):
    mode: Literal["centralized", "decentralized"] = "centralized"
    master: int | None = None
    lead_max_s: float = Field(
        6.0, gt=0, description="bound of 'lead_s: auto' (and the lead before any measurement)"
    )
    lead_miss: float = Field(
        0.02,
        gt=0,
        lt=1,
        description="'lead_s: auto' sends enough early copies that a receiver misses them all "
        "with at most this probability at the measured loss",
    )


class TargetSpec(_M):
    position: Vec
    detection_radius: float = Field(20.0, gt=0)
    identification_radius: float = Field(0.5, gt=0)
    investigators: int = Field(2, ge=1)


class LossSpec(_M):
    model: Literal["none", "bernoulli", "gilbert", "gilbert_time"] = Field(
        "none",
        description="gilbert: Gilbert-Elliott stepped per message (p_gb, p_bg); gilbert_time: "
        "Good/Bad periods in simulated time (mean burst_s, gap_s)",
    )
    p: float = Field(0.0, ge=0, le=1)
    p_gb: float = Field(0.0, ge=0, le=1)
    p_bg: float = Field(1.0, ge=0, le=1)
    loss_good: float = Field(0.0, ge=0, le=1)
    loss_bad: float = Field(1.0, ge=0, le=1)
    burst_s: float = Field(1.0, gt=0, description="gilbert_time: mean burst (Bad) duration, s")
    gap_s: float = Field(10.0, gt=0, description="gilbert_time: mean gap (Good) duration, s")


class PartitionSpec(_M):
    """From ``from_s`` to ``to_s`` the vehicles of ``a`` and ``b`` cannot hear each other
    (``one_way``: only messages from ``a`` to ``b`` are cut)."""

    from_s: float = Field(ge=0)
    to_s: float = Field(gt=0)
    a: list[int] = Field(min_length=1)
    b: list[int] = Field(min_length=1)
    one_way: bool = False


class LinkOverride(_M):
    from_: list[int] = Field(alias="from")
    to: list[int]
    delay_s: float | None = Field(None, ge=0)
    jitter_s: float | None = Field(None, ge=0)
    loss: LossSpec | None = None


class LinkSpec(_M):
    delay_s: float = Field(0.0, ge=0)
    jitter_s: float = Field(0.0, ge=0)
    loss: LossSpec = LossSpec()
    links: list[LinkOverride] = Field(default_factory=list)
    retry_s: float = Field(1.0, gt=0, description="first re-broadcast after this long")
    max_retry_interval_s: float = Field(4.0, gt=0)
    reack_s: float = Field(2.0, gt=0)
    partitions: list[PartitionSpec] = Field(default_factory=list)
    copy_interval_s: float = Field(
        0.5, gt=0, description="spacing of the early copies of a decision stamped ahead"
    )


class FailureSpec(_M):
    vehicle: int
    at_s: float = Field(ge=0)


class Mission(_M):
    """A refswarm mission file."""

    name: str
    description: str = ""
    duration_s: float = Field(gt=0)
    dt_ref: float = Field(0.01, gt=0, description="reference-system step, s")
    seed: int = Field(0, ge=0)
    dim: Literal[2, 3] = 2
    history_s: float = Field(30.0, gt=0, description="replica history horizon H")
    record_every: int = Field(10, ge=1, description="recorder sample every N ticks")
    checksum_period_s: float = Field(0.0, ge=0, description="0: no checksum exchange")
    blend_omega: float = Field(2.0, gt=0, description="setpoint correction w_b (spec §4.3)")
    observer: int | None = Field(None, description="vehicle whose view of the team is plotted")
    safety_distance_m: float = Field(0.5, gt=0, description="d_safe: closer is a collision")
    ablation_ignore_stamps: bool = Field(
        False, description="diagnostic only: receivers apply late decisions at receipt"
    )
    final_window_s: float = Field(5.0, gt=0, description="window of final_* metrics")
    home: list[float] | None = Field(
        None,
        min_length=3,
        max_length=3,
        description="[lat deg, lon deg, alt m AMSL] of the origin, for MAVLink (--mavlink)",
    )
    reference: ReferenceSpec = ReferenceSpec()
    team: TeamSpec
    decision_making: DecisionSpec = DecisionSpec()
    obstacles: list[Vec] = Field(default_factory=list)
    targets: list[TargetSpec] = Field(default_factory=list)
    trajectories: dict[str, TrajectorySpec] = Field(default_factory=dict)
    tasks: list[TaskSpec] = Field(min_length=1)
    rules: list[RuleSpec] = Field(default_factory=list)
    link: LinkSpec = LinkSpec()
    failures: list[FailureSpec] = Field(default_factory=list)
    criteria: dict[str, str] = Field(default_factory=dict)


def json_schema() -> dict:
    return Mission.model_json_schema(by_alias=True)


__all__ = ["Mission", "json_schema"]
