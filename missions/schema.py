"""Mission-file schema (pydantic v2), exported as JSON Schema by ``refswarm schema``.

A mission names the duration and time step, the seed, the team (id, kind, role, initial state,
true-parameter perturbation), the reference parameters (10.3), (10.7), (10.8), obstacles,
targets, named desired trajectories, tasks (trajectory assignments, parameter changes, subset
assignments, vehicle loss), decision rules (at a time, on an event), the link (delay, jitter,
loss, per link), scheduled failures and the pass criteria over the score metrics.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PrivateAttr,
    Tag,
    field_validator,
)

#: Physical ranges of the numbers in a mission file (every number must also be finite).
MAX_COORD_M = 1e6  # positions, offsets, distances: 1000 km
MAX_SPEED_MPS = 1e3
MAX_DURATION_S = 1e5  # about 28 h of simulated time
MAX_DELAY_S = 60.0
MIN_DT_S = 1e-4
MAX_DT_S = 1.0
#: Longest lists (the loader refuses any list longer than 10 000 before this).
MAX_VEHICLES = 255  # the id range 1..255
MAX_OBSTACLES = 1000
MAX_WAYPOINTS = 1000

Coord = Annotated[float, Field(ge=-MAX_COORD_M, le=MAX_COORD_M)]
Speed = Annotated[float, Field(ge=-MAX_SPEED_MPS, le=MAX_SPEED_MPS)]
#: A position-like vector of the mission's dimension (``dim``), m.
Vec = Annotated[list[Coord], Field(min_length=2, max_length=3)]
#: A velocity vector of the mission's dimension, m/s.
VelVec = Annotated[list[Speed], Field(min_length=2, max_length=3)]
Length = Annotated[float, Field(gt=0, le=MAX_COORD_M)]
Option = (
    Annotated[int, Field(ge=-(10**9), le=10**9)] | Annotated[float, Field(ge=-1e12, le=1e12)] | None
)
SLUG = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class ReferenceSpec(_M):
    """Reference-system parameters: (10.3) and the spec's validated proposals (§2.6)."""

    zeta: float = Field(0.9, gt=0, le=100, description="damping (10.3)")
    omega0: float = Field(0.7, gt=0, le=100, description="natural frequency, rad/s (10.3)")
    alpha: float = Field(
        -0.5,
        ge=-1e9,
        lt=0,
        description="d^-6 coefficient of (10.7), m^7/s^2 (attraction: negative)",
    )
    beta: float = Field(
        0.5,
        gt=0,
        le=1e12,
        description="d^-12 coefficient of (10.7), m^13/s^2; the references' zero-force "
        "spacing is (beta/|alpha|)^(1/6) m (defaults: 1 m; `refswarm check` prints it)",
    )
    gamma: float = Field(8.0, ge=0, le=1e9, description="obstacle coefficient of (10.8), m^3/s^2")
    r_cut: float = Field(6.0, gt=0, le=1e4, description="collision cut-off (force-shifted), m")
    r_obstacle: float = Field(4.0, gt=0, le=1e4, description="obstacle activation radius, m")
    accel_max: float | None = Field(
        None,
        gt=0,
        le=1e4,
        description="EXTENSION: smooth isotropic limit of every reference acceleration, m/s^2 "
        "(refswarm.dynamics.team_reference.limit_acceleration); choose it below what the vehicles can "
        "do, e.g. (thrust - drag at cruise) / heaviest mass with a margin for the controller; "
        "null (default): unlimited, the dissertation's reference",
    )
    speed_max: float | None = Field(
        None,
        gt=0,
        le=MAX_SPEED_MPS,
        description="EXTENSION: soft speed limit of the references, m/s (a governor inside the "
        "acceleration limit; needs accel_max); null: none",
    )
    closing_damping: float = Field(
        0.0,
        ge=0,
        le=1e3,
        description="EXTENSION: anticipatory pair term, 1/s: references closing on each other "
        "within r_damping are pushed apart in proportion to the closing speed "
        "(refswarm.dynamics.team_reference.closing_damping_force); needed with a low accel_max when "
        "groups cross head-on; 0 (default): off, the dissertation's (10.7) only",
    )
    r_damping: float = Field(5.0, gt=0, le=1e4, description="range of closing_damping, m")
    obstacle_damping: float = Field(
        0.0,
        ge=0,
        le=1e3,
        description="EXTENSION: anticipatory obstacle term, 1/s: a reference heading for an obstacle "
        "within r_obstacle_damping is pushed away in proportion to its approach speed "
        "(refswarm.dynamics.team_reference.obstacle_damping_force), so that it turns early and "
        "gently enough for a vehicle with actuator limits to follow; 0 (default): off, (10.8) only",
    )
    r_obstacle_damping: float = Field(4.0, gt=0, le=1e4, description="range of obstacle_damping, m")


class VehicleSpec(_M):
    id: int = Field(ge=1, le=255, description="vehicle id, 1..255, unique in the team")
    kind: str | None = Field(None, description="vehicle kind (default: team.kind)")
    role: Literal["master", "slave", "member"] = Field(
        "member", description="at most one master (the centralized decision maker)"
    )
    position: Vec | None = Field(
        None, description="initial reference position, m, `dim` numbers (else random)"
    )
    velocity: VelVec | None = Field(None, description="initial velocity, m/s, `dim` numbers")
    options: dict[str, Option] | None = Field(
        None, description="options of the vehicle's kind (see team.kind), over team.options"
    )
    perturbation: float | None = Field(
        None,
        ge=0,
        lt=1,
        description="relative error of the true parameters vs nominal (pointmass: mass, drags; quadrotor: mass, inertias)",
    )


class InitialSpec(_M):
    """Random initial reference positions (docs/ch10-cooperative.md §2.6): a disc about the first desired point."""

    spread_radius: float = Field(3.0, ge=0, le=1e5, description="m")
    min_spacing: float = Field(1.0, ge=0, le=1e4, description="m")


class TeamSpec(_M):
    vehicles: list[VehicleSpec] = Field(min_length=1, max_length=MAX_VEHICLES)
    groups: dict[str, Annotated[list[int], Field(max_length=MAX_VEHICLES)]] = Field(
        default_factory=dict, max_length=MAX_VEHICLES
    )
    kind: str = Field("ideal", description="vehicle kind (filled in by refswarm schema)")
    options: dict[str, Option] = Field(default_factory=dict)
    perturbation: float = Field(0.0, ge=0, lt=1)
    initial: InitialSpec = InitialSpec()


class TrajectorySpec(_M):
    """A desired trajectory (dynamics/trajectories.py); one model per ``type`` below."""

    type: str


class LineTrajectory(TrajectorySpec):
    """p(t) = origin + velocity t."""

    type: Literal["line"]
    origin: Vec
    velocity: VelVec


class SinusoidTrajectory(TrajectorySpec):
    """p(t) = origin + velocity t + amplitude sin(2 pi t / period + phase)."""

    type: Literal["sinusoid"]
    origin: Vec
    velocity: VelVec
    amplitude: Vec
    period: float = Field(gt=0, le=MAX_DURATION_S, description="s")
    phase: float = Field(0.0, ge=-1e3, le=1e3, description="rad")


class CircleTrajectory(TrajectorySpec):
    """A horizontal circle about ``center``."""

    type: Literal["circle"]
    center: Vec
    radius: Length = Field(description="m")
    period: float = Field(gt=0, le=MAX_DURATION_S, description="s (one revolution)")
    phase: float = Field(0.0, ge=-1e3, le=1e3, description="rad")


class HoldTrajectory(TrajectorySpec):
    """Stay at ``point``."""

    type: Literal["hold"]
    point: Vec


class WaypointsTrajectory(TrajectorySpec):
    """Straight legs through ``points`` at constant ``speed``, then hold the last one."""

    type: Literal["waypoints"]
    points: list[Vec] = Field(min_length=2, max_length=MAX_WAYPOINTS)
    speed: float = Field(gt=0, le=MAX_SPEED_MPS, description="m/s")


class LawnmowerTrajectory(TrajectorySpec):
    """A boustrophedon survey: ``legs`` legs of ``leg_length`` m along x, ``lane_spacing`` m
    apart, turning to ``side`` (+1: +y, -1: -y)."""

    type: Literal["lawnmower"]
    origin: Vec
    leg_length: Length = Field(description="m")
    lane_spacing: Length = Field(description="m")
    speed: float = Field(gt=0, le=MAX_SPEED_MPS, description="m/s")
    legs: int = Field(ge=1, le=10_000)
    side: Literal[-1, 1] = 1


#: Any trajectory, told apart by its ``type`` (a discriminated union).
AnyTrajectory = Annotated[
    LineTrajectory
    | SinusoidTrajectory
    | CircleTrajectory
    | HoldTrajectory
    | WaypointsTrajectory
    | LawnmowerTrajectory,
    Field(discriminator="type"),
]
TRAJECTORY_TYPES = ("line", "sinusoid", "circle", "hold", "waypoints", "lawnmower")


def _named_or_inline(v) -> str:
    return "inline" if isinstance(v, dict) else "name"


TrajectoryRef = Annotated[
    Annotated[str, Tag("name")] | Annotated[AnyTrajectory, Tag("inline")],
    Discriminator(_named_or_inline),
]


class ActionSpec(_M):
    vehicles: str | list[int] = Field(
        "all", description="all | payload | rest | a group name | a list of ids"
    )
    trajectory: TrajectoryRef | None = Field(
        None,
        description="a named trajectory, an inline one, 'payload' (hold at the decision's "
        "point) or 'task:N' (the vehicle's trajectory in task N)",
    )
    offset: Vec | None = Field(None, description="added to the trajectory, m")
    lane_offset: Vec | None = Field(
        None, description="the j-th selected vehicle gets j * lane_offset added"
    )
    blend_s: float = Field(
        0.0, ge=0, le=MAX_DURATION_S, description="quintic blend duration (C^2), s"
    )
    beta: float | None = Field(
        None,
        gt=0,
        le=1e12,
        description="new beta of (10.7), ramped; spacing (beta/|alpha|)^(1/6) m",
    )
    ramp_s: float = Field(
        0.0, ge=0, le=MAX_DURATION_S, description="log-smoothstep ramp of beta, s"
    )
    pair_beta_scale: float | None = Field(
        None, gt=0, le=1e6, description="beta factor inside the set"
    )
    deactivate: bool = Field(False, description="drop the vehicles (vehicle lost, §1.7)")
    reactivate: bool = Field(
        False,
        description="take lost vehicles of the payload back into the team (vehicle back, §1.8): "
        "their reference restarts from the state the decision carries",
    )


class TaskSpec(_M):
    number: int = Field(ge=1, le=255)
    name: str = Field(max_length=200)
    actions: list[ActionSpec] = Field(default_factory=list, max_length=1000)
    once_per_ref: bool = True


class RuleSpec(_M):
    """A decision rule: ``at_s`` (timed, by ``issuer``) or ``on`` an event."""

    task: int = Field(ge=1, le=255)
    at_s: float | None = Field(None, ge=0, le=MAX_DURATION_S, description="s")
    issuer: int | None = Field(None, ge=1, le=255)
    on: Literal["target_detected", "target_reached", "vehicle_lost", "vehicle_back"] | None = None
    select: int = Field(
        0, ge=0, le=MAX_VEHICLES, description="send the N vehicles closest to the point"
    )
    vehicles: list[int] = Field(default_factory=list, max_length=MAX_VEHICLES)
    lead_s: Annotated[float, Field(ge=0, le=MAX_DELAY_S)] | Literal["auto"] = Field(
        0.0,
        description="stamp the decision this far in the future (s), or 'auto': the lead the "
        "issuer measures from its acknowledgements (one-way latency + the early copies the "
        "measured loss needs), at most decision_making.lead_max_s (docs/reliable-delivery.md)",
    )


class DecisionSpec(_M):
    mode: Literal["centralized", "decentralized"] = "centralized"
    master: int | None = Field(None, ge=1, le=255)
    lead_max_s: float = Field(
        6.0,
        gt=0,
        le=MAX_DELAY_S,
        description="bound of 'lead_s: auto' (and the lead before any measurement), s",
    )
    lead_miss: float = Field(
        0.02,
        gt=0,
        lt=1,
        description="'lead_s: auto' sends enough early copies that a receiver misses them all "
        "with at most this probability at the measured loss",
    )
    lead_miss_per: Literal["blind", "receiver", "decision"] = Field(
        "blind",
        description="'receiver': lead_miss for one receiver at the mean measured loss; "
        "'decision': for the whole decision (any receiver) under the loss's posterior "
        "predictive, early copies half a round trip apart (more bytes, every vehicle on time); "
        "'blind': 'decision' for the copies no ack can inform (latency unknown, or 3 x latency "
        "beyond lead_max_s), else 'receiver' (docs/reliable-delivery.md)",
    )


class TargetSpec(_M):
    position: Vec
    detection_radius: Length = Field(20.0, description="m")
    identification_radius: Length = Field(0.5, description="m")
    investigators: int = Field(2, ge=1, le=MAX_VEHICLES, description="at most the team size")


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
    burst_s: float = Field(
        1.0, gt=0, le=MAX_DURATION_S, description="gilbert_time: mean burst (Bad) duration, s"
    )
    gap_s: float = Field(
        10.0, gt=0, le=MAX_DURATION_S, description="gilbert_time: mean gap (Good) duration, s"
    )


class PartitionSpec(_M):
    """From ``from_s`` to ``to_s`` the vehicles of ``a`` and ``b`` cannot hear each other
    (``one_way``: only messages from ``a`` to ``b`` are cut)."""

    from_s: float = Field(ge=0, le=MAX_DURATION_S, description="s")
    to_s: float = Field(gt=0, le=MAX_DURATION_S, description="s")
    a: list[int] = Field(min_length=1, max_length=MAX_VEHICLES)
    b: list[int] = Field(min_length=1, max_length=MAX_VEHICLES)
    one_way: bool = False


class OutageSpec(_M):
    """From ``from_s`` to ``to_s`` vehicle ``vehicle`` has no link at all (radio or session
    down): nothing it sends or is sent arrives, and its teammates see it lost once the outage
    has lasted ``link.lease_s`` (unlike a partition), present again when it ends."""

    vehicle: int = Field(ge=1, le=255)
    from_s: float = Field(ge=0, le=MAX_DURATION_S, description="s")
    to_s: float = Field(gt=0, le=MAX_DURATION_S, description="s")


class LinkOverride(_M):
    from_: list[int] = Field(alias="from", max_length=MAX_VEHICLES)
    to: list[int] = Field(max_length=MAX_VEHICLES)
    delay_s: float | None = Field(None, ge=0, le=MAX_DELAY_S, description="s")
    jitter_s: float | None = Field(None, ge=0, le=MAX_DELAY_S, description="s")
    loss: LossSpec | None = None


class LinkSpec(_M):
    delay_s: float = Field(0.0, ge=0, le=MAX_DELAY_S, description="s")
    jitter_s: float = Field(0.0, ge=0, le=MAX_DELAY_S, description="s")
    loss: LossSpec = LossSpec()
    links: list[LinkOverride] = Field(default_factory=list, max_length=1000)
    retry_s: float = Field(
        1.0, gt=0, le=MAX_DELAY_S, description="first re-broadcast after this long, s"
    )
    max_retry_interval_s: float = Field(4.0, gt=0, le=MAX_DELAY_S, description="s")
    reack_s: float = Field(2.0, gt=0, le=MAX_DELAY_S, description="s")
    partitions: list[PartitionSpec] = Field(default_factory=list, max_length=100)
    outages: list[OutageSpec] = Field(default_factory=list, max_length=100)
    lease_s: float = Field(
        2.0,
        gt=0,
        le=MAX_DURATION_S,
        description="liveliness lease: a vehicle whose link is down (outages) this long is "
        "seen lost by its teammates, s",
    )
    copy_interval_s: float = Field(
        0.5,
        gt=0,
        le=MAX_DELAY_S,
        description="spacing of the early copies of a decision stamped ahead, s",
    )


class FailureSpec(_M):
    vehicle: int = Field(ge=1, le=255)
    at_s: float = Field(ge=0, le=MAX_DURATION_S, description="s")


class Mission(_M):
    """A refswarm mission file."""

    name: str = Field(
        description="a slug: 1-64 letters, digits, '-' or '_' (it names the run directory)"
    )
    description: str = Field("", max_length=10_000)
    duration_s: float = Field(gt=0, le=MAX_DURATION_S, description="simulated time, s")
    dt_ref: float = Field(
        0.01,
        ge=MIN_DT_S,
        le=MAX_DT_S,
        description="reference-system step, s (at most duration_s)",
    )
    seed: int = Field(0, ge=0, le=2**63 - 1)
    dim: Literal[2, 3] = Field(2, description="2 or 3; every vector has dim numbers")
    history_s: float = Field(
        30.0,
        gt=0,
        le=3600,
        description="replica history horizon H, s: longer than the worst link delay + jitter "
        "plus the first re-broadcast (link.retry_s), so that late decisions can be replayed",
    )
    record_every: int = Field(10, ge=1, le=10**6, description="recorder sample every N ticks")
    checksum_period_s: float = Field(
        0.0, ge=0, le=MAX_DURATION_S, description="0: no checksum exchange"
    )
    blend_omega: float = Field(2.0, gt=0, le=1e3, description="setpoint correction w_b, rad/s")
    observer: int | None = Field(
        None, ge=1, le=255, description="vehicle whose view of the team is plotted"
    )
    safety_distance_m: float = Field(
        0.5, gt=0, le=1e4, description="d_safe: closer is a collision, m"
    )
    ablation_ignore_stamps: bool = Field(
        False, description="diagnostic only: receivers apply late decisions at receipt"
    )
    final_window_s: float = Field(
        5.0, gt=0, le=MAX_DURATION_S, description="window of final_* metrics, s"
    )
    home: list[float] | None = Field(
        None,
        min_length=3,
        max_length=3,
        description="[lat deg, lon deg, alt m AMSL] of the origin, for MAVLink (--mavlink)",
    )
    reference: ReferenceSpec = ReferenceSpec()
    team: TeamSpec
    decision_making: DecisionSpec = DecisionSpec()
    obstacles: list[Vec] = Field(
        default_factory=list, max_length=MAX_OBSTACLES, description="obstacle points, m"
    )
    targets: list[TargetSpec] = Field(default_factory=list, max_length=100)
    trajectories: dict[str, AnyTrajectory] = Field(default_factory=dict, max_length=1000)
    tasks: list[TaskSpec] = Field(min_length=1, max_length=255)
    rules: list[RuleSpec] = Field(default_factory=list, max_length=1000)
    link: LinkSpec = LinkSpec()
    failures: list[FailureSpec] = Field(default_factory=list, max_length=MAX_VEHICLES)
    criteria: dict[str, str] = Field(
        default_factory=dict,
        max_length=200,
        description="pass criteria: metric name (the properties below, with their units) -> "
        "a condition on its value",
    )

    @field_validator("name")
    @classmethod
    def _slug(cls, v: str) -> str:
        if not SLUG.match(v):
            raise ValueError(
                f"the name {v[:40]!r} is not a slug (1-64 letters, digits, '-' or '_', "
                "starting with a letter or digit, e.g. target-detection)"
            )
        return v

    @field_validator("home")
    @classmethod
    def _home(cls, v):
        if v is not None:
            lat, lon, alt = v
            if not (-90 <= lat <= 90 and -180 <= lon <= 180 and -1000 <= alt <= 1e5):
                raise ValueError("home is [lat -90..90 deg, lon -180..180 deg, alt -1000..1e5 m]")
        return v


def _document(schema: dict) -> dict:
    """Add what pydantic cannot know: metric names and units, vehicle kinds and options."""
    from refswarm.missions.build import VEHICLE_KINDS, kind_options
    from refswarm.missions.scoring import CRITERION_SYNTAX, metric_docs

    props = schema["properties"]
    docs = metric_docs()
    props["criteria"]["propertyNames"] = {"enum": sorted(docs)}
    props["criteria"]["properties"] = {
        name: {"type": "string", "description": f"[{unit}] {text}"}
        for name, (unit, text) in sorted(docs.items())
    }
    props["criteria"]["additionalProperties"] = {"type": "string"}
    props["criteria"]["description"] += f": {CRITERION_SYNTAX}"
    kinds = sorted(VEHICLE_KINDS)
    team = schema["$defs"]["TeamSpec"]["properties"]
    lines = [
        f"{k}: " + (", ".join(f"{o}={d}" for o, d in sorted(kind_options(k).items())) or "none")
        for k in kinds
    ]
    team["kind"]["enum"] = kinds
    team["kind"]["description"] = "vehicle kind; options (default values): " + "; ".join(lines)
    schema["$defs"]["VehicleSpec"]["properties"]["kind"]["anyOf"][0]["enum"] = kinds
    return schema

    # where the model came from (file, its text and the line of every field), set by the loader
    _origin: Any = PrivateAttr(default=None)


def json_schema() -> dict:
    """The mission files' JSON Schema (draft 2020-12), documented (``refswarm schema``)."""
    from refswarm.missions import loader

    schema = Mission.model_json_schema(by_alias=True)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["description"] = (
        "A refswarm mission file (YAML). The file: at most "
        f"{loader.MAX_BYTES // 1024} KiB of UTF-8, one document, no aliases or tags, nesting "
        f"at most {loader.MAX_DEPTH} levels, lists of at most {loader.MAX_ITEMS} items, "
        f"{loader.MAX_NODES} values in all, no duplicate keys. Every number is finite and "
        "within the stated range; every vector has `dim` numbers."
    )
    return _document(schema)


__all__ = [
    "AnyTrajectory",
    "Mission",
    "TRAJECTORY_TYPES",
    "TrajectorySpec",
    "json_schema",
]
