"""Vehicle kinds: what moves the vehicle along its tracked setpoint (a small registry).

A *mover* is the plant plus its motion controller.  At every reference tick it receives the
tracked setpoint ``(p, v, a, j)`` of its own reference (position, velocity, acceleration and
jerk) at the start of the tick and the one at its end, and advances its plant by one tick
``dt_ref`` (in ``substeps`` fixed RK4 steps).

* ``ideal``: actual = setpoint (the dissertation's Chapter 10 assumption of perfect tracking).
* ``pointmass``: :class:`refswarm.dynamics.pointmass.PointMass` with uncertain mass and drag driven by
  the Theorem 2.4.1 :class:`refswarm.agents.control.compensator.AdaptiveCompensator` (amplitude and
  rate-limited thrust), whose reference model is made to follow the vehicle's own team
  reference by exact inversion (spec ch2 §3.6).

* ``quadrotor``: the Chapter 3 flyable quadrotor (:mod:`refswarm.agents.quadrotor_flight`: the
  Theorem 3.3.1 attitude/altitude controller under PWM^2 amplitude and rate limits, with the
  position outer loop) tracking its team reference's position, velocity and acceleration.

New kinds register with :func:`register_kind`; a factory takes ``(dim, p0, v0, options)`` and
returns a mover.  Unknown option names raise ``ValueError`` naming the option.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from refswarm.agents.control.compensator import (
    AdaptiveCompensator,
    CompensatorDesign,
    CompensatorInitial,
    CompensatorLimits,
    ThetaRSingular,
)
from refswarm.agents.control.compensator_kernel import pack_constants
from refswarm.agents.control.design import ExactInversion, ReferenceModel, desired_reference_input
from refswarm.agents.control.observers.double_integrator import pack_observer
from refswarm.agents.control.position import PositionLoopGains
from refswarm.agents.pointmass_tick import STATUS_SINGULAR, pointmass_tick
from refswarm.agents.position_sensing import SENSING_DEFAULTS, PositionSensor, velocity_observer
from refswarm.agents.quadrotor_flight import FlyableQuadrotor, PwmLimits, flyable_configuration
from refswarm.agents.quadrotor_flight import Setpoint as FlightSetpoint
from refswarm.dynamics.pointmass import (
    V_SCALE,
    PointMass,
    pointmass_regressor,
    pointmass_regressor_jacobian,
)


@dataclass(frozen=True)
class Setpoint:
    """Tracked setpoint of one vehicle at a tick: position, velocity, acceleration, jerk."""

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray


class Mover(Protocol):
    dim: int
    saturation_violations: int

    def position(self) -> np.ndarray: ...

    def velocity(self) -> np.ndarray: ...

    def control(self) -> np.ndarray: ...

    def step(self, sp: Setpoint, dt_ref: float, end: Setpoint) -> None: ...


MoverFactory = Callable[[int, np.ndarray, np.ndarray, dict], Mover]
VEHICLE_KINDS: dict[str, MoverFactory] = {}


def register_kind(name: str) -> Callable[[MoverFactory], MoverFactory]:
    """Decorator: make ``name`` a vehicle kind of mission files."""

    def deco(factory: MoverFactory) -> MoverFactory:
        VEHICLE_KINDS[name] = factory
        return factory

    return deco


def make_mover(kind: str, dim: int, p0, v0, options: dict | None = None) -> Mover:
    if kind not in VEHICLE_KINDS:
        raise ValueError(f"unknown vehicle kind {kind!r}; known: {sorted(VEHICLE_KINDS)}")
    return VEHICLE_KINDS[kind](
        dim, np.asarray(p0, float).copy(), np.asarray(v0, float).copy(), dict(options or {})
    )


def _take(options: dict, defaults: dict, kind: str) -> dict:
    unknown = set(options) - set(defaults)
    if unknown:
        raise ValueError(f"{kind}: unknown option(s) {sorted(unknown)}; known: {sorted(defaults)}")
    return {**defaults, **options}


class IdealMover:
    """Perfect tracking: the actual state is the tracked setpoint (§10.2.1, assumption 3)."""

    saturation_violations = 0

    def __init__(self, dim: int, p0: np.ndarray, v0: np.ndarray) -> None:
        self.dim = dim
        self._p = p0
        self._v = v0
        self._u = np.zeros(dim)

    def position(self) -> np.ndarray:
        return self._p

    def velocity(self) -> np.ndarray:
        return self._v

    def control(self) -> np.ndarray:
        return self._u

    def step(self, sp: Setpoint, dt_ref: float, end: Setpoint) -> None:
        self._p = end.p
        self._v = end.v


@register_kind("ideal")
def _ideal(dim: int, p0, v0, options: dict) -> IdealMover:
    _take(options, {}, "ideal")
    return IdealMover(dim, p0, v0)


POINTMASS_DEFAULTS = dict(
    mass=2.0,  # nominal (what the controller's initial estimates assume), kg
    drag_linear=0.5,  # N s/m
    drag_quadratic=0.1,  # N s^2/m^2
    true_mass=None,  # the real plant (default: the nominal value; missions perturb it)
    true_drag_linear=None,
    true_drag_quadratic=None,
    u_max=8.0,  # N per axis
    du_max=40.0,  # N/s per axis
    omega=2.0,  # reference-model natural frequency (rad/s), faster than the team's 0.7
    zeta=1.0,
    Tr=0.05,  # input filter of the augmented reference (2.31)
    gamma=0.2,  # learning rates Gamma1 = Gamma_r = Gamma2 = Gamma3
    Ku=20.0,
    k_lambda=1.0,
    substeps=1,
    anchor_radius=5.0,  # m: re-centre the controller's frame (see PointMassMover)
    **SENSING_DEFAULTS,  # position-only sensing (refswarm.agents.position_sensing), off by default
)


class PointMassMover:
    """Point mass + Theorem 2.4.1 compensator (one MIMO compensator for all axes).

    One MIMO compensator rather than one per axis: Theorem 2.3.1 allows an unknown full
    ``B``, so thrust misalignment coupling the axes stays inside its assumptions, and one
    evaluation per step costs about a third of three scalar ones in numpy (per-call
    overhead dominates at these sizes).

    The compensator's reference model ``dx_r1 = A_r x_r1 + B_r x_r2`` is driven by the exact
    inversion of the tracked setpoint: ``x_d = [p, v]``, ``dx_d = [v, a]``,
    ``ddx_d = [a, j]`` (spec ch2 §3.6), held over the tick (zero-order hold), and starts on it,
    so that without saturation the reference model *is* the vehicle's own team reference.
    """

    def __init__(self, dim: int, p0: np.ndarray, v0: np.ndarray, options: dict) -> None:
        o = _take(options, POINTMASS_DEFAULTS, "pointmass")
        self.dim = d = dim
        self.substeps = int(o["substeps"])
        m = float(o["mass"])
        c1 = float(o["drag_linear"])
        c2 = float(o["drag_quadratic"])
        self.plant = PointMass(
            dim=d,
            mass=float(o["true_mass"] if o["true_mass"] is not None else m),
            drag_linear=float(o["true_drag_linear"] if o["true_drag_linear"] is not None else c1),
            drag_quadratic=float(
                o["true_drag_quadratic"] if o["true_drag_quadratic"] is not None else c2
            ),
        )
        w, z = float(o["omega"]), float(o["zeta"])
        kp, kd = w * w, 2.0 * z * w
        I, Z = np.eye(d), np.zeros((d, d))
        Ar = np.block([[Z, I], [-kp * I, -kd * I]])
        b_r = kp
        Br = np.vstack([Z, b_r * I])
        self.ref = ReferenceModel(Ar=Ar, Br=Br, Tr=float(o["Tr"]))
        g = float(o["gamma"])
        design = CompensatorDesign(
            reference=self.ref,
            regressor=pointmass_regressor,
            jacobian=pointmass_regressor_jacobian,
            s=3 * d,
            Lambda=np.eye(d),
            R1=np.eye(2 * d),
            R2=0.1 * np.eye(d),
            k_lambda=float(o["k_lambda"]),
            Ku=float(o["Ku"]),
            Gamma1=g,
            Gamma_r=g,
            Gamma2=g,
            Gamma3=g,
        )
        # initial estimates: the ideal parameters of the *nominal* model (m, c1, c2)
        Theta = np.hstack([-m * kp * I, (c1 - m * kd) * I, (c2 * V_SCALE) * I])
        Theta_r = m * b_r * I
        Bt = np.hstack([Z, I / m])
        Theta2 = np.zeros((2 * d, 4 * d))
        Theta2[d:, : 3 * d] = -Theta / m
        Theta2[d:, 3 * d :] = I / m
        x0 = np.concatenate([p0, v0])
        xr2, _ = desired_reference_input(
            self.ref, x0, np.concatenate([v0, np.zeros(d)]), np.zeros(2 * d)
        )
        u0 = c1 * v0 + c2 * np.abs(v0) * v0
        initial = CompensatorInitial(
            xr1=x0.copy(),
            xr2=xr2,
            u=np.clip(u0, -float(o["u_max"]), float(o["u_max"])),
            Theta1=np.hstack([Theta, Theta_r, Bt]),
            Theta_r=Theta_r,
            Theta2=Theta2,
            Theta3=Bt,
        )
        self.limits = CompensatorLimits(float(o["u_max"]), float(o["du_max"]))
        self.ctrl = AdaptiveCompensator(design, initial, self.limits, variant="V1")
        self.n = 2 * d
        self.z = np.concatenate([x0, self.ctrl.initial_state()])
        # position-only sensing: the compensator sees [y, vhat] from the Chapter 7 observer
        self.observer = None
        if int(o["position_only"]):
            self.sensor = PositionSensor(d, o, p0)
            self.observer = velocity_observer(d, o)
            self.y = self.sensor.measure(np.asarray(p0, dtype=float))
            s_obs = self.observer.initial_state(self.y, self.y, np.zeros(d))
            f = self.sensor.filter
            self.n_filt = 0 if f is None else f.size
            parts = [self.z] + ([f.initial_state(self.y)] if f is not None else []) + [s_obs]
            self.n_ctrl = self.z.size
            self.z = np.concatenate(parts)
        self.saturation_violations = 0
        self.anchor = np.zeros(d)
        self.anchor_radius = float(o["anchor_radius"])
        self.reanchors = 0
        sl = self.ctrl.slices
        self._xr1 = slice(self.n + sl["xr1"].start, self.n + sl["xr1"].start + d)
        self._xr2 = slice(self.n + sl["xr2"].start, self.n + sl["xr2"].stop)
        self._u = slice(self.n + sl["u"].start, self.n + sl["u"].stop)
        self.clamp_max = 0.0  # the largest move of the post-step amplitude clamp, N
        self._reanchor()
        self._pack()

    def position(self) -> np.ndarray:
        return self.z[: self.dim]

    def velocity(self) -> np.ndarray:
        return self.z[self.dim : self.n]

    def control(self) -> np.ndarray:
        return self.ctrl.output(self.z[self.n :])

    def _reanchor(self) -> None:
        """Move the controller's frame origin to the current position.

        The plant is translation invariant but the regressor ``F = [p, v, |v| v]`` is not:
        the adaptation's effective gain grows like ``Gamma |p|^2`` and RK4 at 10 ms loses
        stability some tens of metres from the origin.  So the controller works in a frame
        centred near the vehicle, re-centred when the vehicle is ``anchor_radius`` away.  A
        shift by ``D`` moves ``x_r1`` and, since ``b_r = k_p``, ``x_r2`` by ``-D``; the ideal
        parameters are the same in every frame, so the estimates are kept.
        """
        delta = self._sensed_position() - self.anchor
        self.anchor = self.anchor + delta
        self.z[self._xr1] -= delta
        self.z[self._xr2] -= delta
        self.reanchors += 1

    def _sensed_position(self) -> np.ndarray:
        """What the controller knows of the position (the measurement when position-only)."""
        return self.z[: self.dim] if getattr(self, "observer", None) is None else self.y

    def velocity_estimate(self) -> np.ndarray:
        """The observed velocity (position-only sensing) or the true one."""
        if self.observer is None:
            return self.velocity()
        s = self.z[self.n_ctrl + self.n_filt :]
        return s[self.dim : 2 * self.dim].copy()

    def _pack(self) -> None:
        """Constants of the compiled tick (:mod:`refswarm.agents.pointmass_tick`)."""
        d, n = self.dim, self.n
        self._cc, self._dims = pack_constants(self.ctrl)
        inv = ExactInversion(self.ref)
        self._inv = np.ascontiguousarray(
            np.concatenate([inv._ArT.ravel(), inv._BpT.ravel(), inv._TrT.ravel()])
        )
        po = self.observer is not None
        self._oc = pack_observer(self.observer) if po else np.zeros(1)
        nc = self.n_ctrl if po else self.z.size
        nf = self.n_filt if po else 0
        self._lay = np.array([d, nc, nf, int(po), self.substeps], dtype=np.int64)
        f = self.sensor.filter if po else None
        p = self.plant
        self._fp = np.array(
            [0.0, self.anchor_radius, self.limits.u_max, self.limits.du_max, p.mass,
             p.drag_linear, p.drag_quadratic, f.wn if f else 0.0, f.zeta if f else 0.0,
             self.ctrl.singular_tol, self.limits.u_max],
        )  # fmt: skip
        self._sp = np.empty((4, d))
        self._u_own = np.empty(d)
        self._no_y = np.zeros(d)
        del n

    def step(self, sp: Setpoint, dt_ref: float, end: Setpoint | None = None) -> None:
        """Advance one tick tracking ``sp`` (the setpoint at the start of the tick, held).

        The tick is the compiled :func:`refswarm.agents.pointmass_tick.pointmass_tick`; a
        position-only vehicle first takes one (quantised, noisy) position sample.
        """
        if self.observer is not None:
            self.y = self.sensor.measure(self.z[: self.dim])
        buf = self._sp
        buf[0], buf[1], buf[2], buf[3] = sp.p, sp.v, sp.a, sp.j
        self._fp[0] = dt_ref / self.substeps
        z, anchor = self.z.copy(), self.anchor.copy()
        stats = np.array(
            [self.saturation_violations, self.clamp_max, self.reanchors, 0.0], dtype=float
        )
        y = self._no_y if self.observer is None else np.ascontiguousarray(self.y, dtype=float)
        pointmass_tick(
            z, anchor, y, buf, self._cc, self._dims, self._oc, self._inv, self._lay,
            self._fp, stats, self._u_own,
        )  # fmt: skip
        self.saturation_violations = int(stats[0])
        self.clamp_max = float(stats[1])
        self.reanchors = int(stats[2])
        self.anchor = anchor
        if stats[3] == STATUS_SINGULAR:
            raise ThetaRSingular(f"Theta_r is singular after a point-mass step ({z.tolist()})")
        if stats[3] != 0.0:
            raise FloatingPointError("point-mass closed loop diverged")
        self.z = z


@register_kind("pointmass")
def _pointmass(dim: int, p0, v0, options: dict) -> PointMassMover:
    return PointMassMover(dim, p0, v0, options)


QUADROTOR_DEFAULTS = dict(
    altitude=10.0,  # m above the origin, for a 2-D team (held by the altitude channel)
    yaw=0.0,  # rad, the yaw setpoint
    true_mass_factor=None,  # the real vehicle: mass x this (default 1; missions perturb it)
    true_inertia_factor=None,  # every inertia x this
    p2_max=1.0,  # PWM^2 bound (Section 3.4 vehicle: 200 N per rotor at 1)
    rate_max=10.0,  # |dp2/dt| bound, 1/s
    dt=0.005,  # controller step (must divide dt_ref)
    position_omega=1.2,  # rad/s, the position loop (critically damped: kp = w^2, kv = 2 w)
    inertia_scale=1.0,  # nominal (and true, before the perturbation) inertias = Section 3.4 x this
)


class QuadrotorMover:
    """The flyable quadrotor (Chapter 3 + position loop) tracking the team reference.

    Frames: the team frame is ``(x, y)`` = (North, East) for a 2-D team flown at the fixed
    ``altitude`` (NED ``z = -altitude``), or ``(x, y, z)`` = (North, East, Up) for a 3-D team
    (NED ``z = -z``).  At each controller step inside a reference tick the setpoint is the
    tick's start setpoint advanced by its own derivatives, ``p + v tau + a tau^2/2``,
    ``v + a tau``, ``a + j tau`` (the team reference is C^2, its jerk is the replica's finite
    difference).  ``saturation_violations`` counts controller steps whose commanded ``p2``
    (the controller's own output at the reshaped reference input, before the final clamp)
    left ``[0, p2_max]`` or moved by more than ``rate_max dt``, beyond round-off (1e-9
    relative): the limits are enforced by reshaping the reference input, so this stays 0;
    with ``mode="clip"`` the clamp does the work and every clamped step counts.
    ``control()`` is the thrust force in the team frame, N.

    ``retarget`` (None by default) is a hook for a vehicle that is also commanded from outside
    (the MAVLink bridge, :mod:`refswarm.agents.mavlink_vehicle`): called at every controller step with
    the team setpoint in NED, it returns the setpoint to fly instead, or None to leave the
    plant unadvanced for that step (motors off: disarmed on the ground).
    """

    retarget: Callable[[FlightSetpoint], FlightSetpoint | None] | None = None

    def __init__(self, dim: int, p0: np.ndarray, v0: np.ndarray, options: dict) -> None:
        from refswarm.dynamics.quadrotor import Quadrotor, QuadrotorParams, hover_state, perturbed

        o = _take(options, QUADROTOR_DEFAULTS, "quadrotor")
        self.dim = dim
        nominal = perturbed(
            QuadrotorParams(convention="P"), mass=1.0, inertia=float(o["inertia_scale"])
        )
        mf = 1.0 if o["true_mass_factor"] is None else float(o["true_mass_factor"])
        jf = 1.0 if o["true_inertia_factor"] is None else float(o["true_inertia_factor"])
        truth = perturbed(nominal, mass=mf, inertia=jf)
        lim = PwmLimits(p2_max=float(o["p2_max"]), rate_max=float(o["rate_max"]))
        w = float(o["position_omega"])
        gains = PositionLoopGains(kp=w * w, kv=2.0 * w, g=nominal.g)
        self.cfg = flyable_configuration(nominal, dt=float(o["dt"]), limits=lim, position=gains)
        self.altitude = float(o["altitude"])
        self.yaw = float(o["yaw"])
        x0 = hover_state(nominal, self._ned(p0), yaw=self.yaw)
        vn = self._ned_vec(v0)
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        x0[6] = c * vn[0] + s * vn[1]  # body velocity of a level vehicle at yaw psi
        x0[7] = -s * vn[0] + c * vn[1]
        x0[8] = vn[2]
        self.vehicle = FlyableQuadrotor(self.cfg, Quadrotor(truth), x0)
        self.mass = nominal.m
        self.saturation_violations = 0
        self.limited_steps = 0
        self.p2_min = float(self.vehicle.p2.min())
        self.p2_max_seen = float(self.vehicle.p2.max())
        self.p2_rate_max = 0.0
        self._rows = np.empty(13)
        self._stats = np.empty(8)

    # ------------------------------------------------------------ frames
    def _ned(self, p: np.ndarray) -> np.ndarray:
        if self.dim == 2:
            return np.array([p[0], p[1], -self.altitude])
        return np.array([p[0], p[1], -p[2]])

    def _ned_vec(self, v: np.ndarray) -> np.ndarray:
        if self.dim == 2:
            return np.array([v[0], v[1], 0.0])
        return np.array([v[0], v[1], -v[2]])

    def _team(self, ned: np.ndarray) -> np.ndarray:
        if self.dim == 2:
            return ned[:2].copy()
        return np.array([ned[0], ned[1], -ned[2]])

    # ------------------------------------------------------------ Mover
    def position(self) -> np.ndarray:
        return self._team(self.vehicle.x[0:3])

    def velocity(self) -> np.ndarray:
        return self._team(self.vehicle.ned_velocity())

    def altitude_m(self) -> float:
        return float(-self.vehicle.x[2])

    def control(self) -> np.ndarray:
        from refswarm.dynamics.quadrotor import J1

        x = self.vehicle.x
        force = -x[12] * J1(x[3:6])[:, 2]  # thrust f_z along -z_b, in NED
        return self._team(force)

    def step(self, sp: Setpoint, dt_ref: float, end: Setpoint | None = None) -> None:
        h = self.cfg.dt
        m = int(round(dt_ref / h))
        if m < 1 or abs(m * h - dt_ref) > 1e-9:
            raise ValueError(f"quadrotor: controller dt {h} must divide dt_ref {dt_ref}")
        veh = self.vehicle
        lim = self.cfg.limits
        box = lim.rate_max * h * (1.0 + 1e-9) + 1e-12
        if self.retarget is None and veh.compiled:  # the whole tick in one compiled call
            rows, st = self._rows, self._stats
            rows[0:3] = self._ned(sp.p)  # NED first: the frame change is exact (negations)
            rows[3:6] = self._ned_vec(sp.v)
            rows[6:9] = self._ned_vec(sp.a)
            rows[9:12] = self._ned_vec(sp.j)
            rows[12] = self.yaw
            st[:7] = (self.limited_steps, self.p2_min, self.p2_max_seen, self.p2_rate_max,
                      self.saturation_violations, lim.p2_max * (1.0 + 1e-9), box)  # fmt: skip
            try:
                veh.advance_steps(rows, m, st)
            finally:
                self.limited_steps, self.saturation_violations = int(st[0]), int(st[4])
                self.p2_min, self.p2_max_seen, self.p2_rate_max = (
                    float(st[1]), float(st[2]), float(st[3]),
                )  # fmt: skip
            return
        for s in range(m):
            tau = s * h
            p = sp.p + sp.v * tau + (0.5 * tau * tau) * sp.a
            v = sp.v + sp.a * tau
            a = sp.a + sp.j * tau
            fsp = FlightSetpoint(self._ned(p), self._ned_vec(v), self._ned_vec(a), self.yaw)
            if self.retarget is not None:
                fsp = self.retarget(fsp)
                if fsp is None:
                    continue
            prev = veh.p2.copy()
            info = veh.step(fsp)
            # observed on the controller's own command (before the clamp to the box)
            p2 = info.p2 if info.p2_commanded is None else info.p2_commanded
            self.limited_steps += bool(info.limited)
            lo, hi = float(p2.min()), float(p2.max())
            rate = float(np.max(np.abs(p2 - prev)))
            self.p2_min = min(self.p2_min, lo)
            self.p2_max_seen = max(self.p2_max_seen, hi)
            self.p2_rate_max = max(self.p2_rate_max, rate / h)
            if lo < -1e-12 or hi > lim.p2_max * (1.0 + 1e-9) or rate > box:
                self.saturation_violations += 1


@register_kind("quadrotor")
def _quadrotor(dim: int, p0, v0, options: dict) -> QuadrotorMover:
    return QuadrotorMover(dim, p0, v0, options)


__all__ = [
    "IdealMover",
    "Mover",
    "POINTMASS_DEFAULTS",
    "PointMassMover",
    "QUADROTOR_DEFAULTS",
    "QuadrotorMover",
    "Setpoint",
    "VEHICLE_KINDS",
    "make_mover",
    "register_kind",
]
