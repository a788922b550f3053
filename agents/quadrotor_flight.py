"""The flyable quadrotor: the Chapter 3 controller, a position outer loop and PWM limits.

This is the configuration missions use (issue 3, item 4).  It differs from the Section 3.4
example in what a real vehicle needs, each change documented in :func:`flyable_configuration`:

- convention P (thrust up, ``p2 = PWM^2 >= 0``), ``k_sz = -1`` so that the scaled altitude is
  the altitude;
- ``p2`` bounded to ``[0, p2_max]`` with a bounded rate ``|dp2/dt| <= rate_max``;
- reference form R12 (docs/ch03-quadrotor.md §2.4), started at the vehicle's current state, so that the
  command is affine in the reference input, ``p2 = h0 + H1 r_s`` (docs/ch03-quadrotor.md §3.10);
- the limits enforced WITHOUT adaptive wind-up through the reference input only, in the
  spirit of Theorem 2.4.1: the controller's own formulas, hence its error dynamics
  (3.42)-(3.44), stay those of Theorem 3.3.1 while the reference absorbs what the actuators
  cannot do.  ``mode="reshape"`` (default) scales the change of the reference input back toward
  the lag state ``u_r`` until the affine command fits the box,
  ``r_s = u_r + lam (r_s,d - u_r)`` with the largest ``lam`` in [0, 1]; this is (2.73)
  ``r = H^{-1}(w_sat)`` with ``w_sat`` chosen on the segment from the "reference at rest"
  command to the desired one, so the reference slows down along its own direction.
  ``mode="reshape-exact"`` is docs/ch03-quadrotor.md §3.10 as written: clip ``p2*`` component-wise and invert
  exactly, ``r_s = r_s,d + H1^{-1}(p2_sat - p2*)``
  (:func:`refswarm.agents.control.saturation.reshape_reference`); it lets a weakly coupled channel
  (altitude) absorb a saturated roll command and produced metre-scale excursions, hence not
  the default.  When even ``u_r`` gives a command outside the box (the state-dependent part
  alone violates it, ``StepInfo.fallback``) the reference input is moved from ``u_r`` by the
  exact inverse onto the nearest admissible command, so the applied command is still the
  controller's own (plain clipping there made stiffer tunings lose the vehicle).
  ``mode="clip"`` (plain clipping, the adaptation unaware) and ``mode="none"`` are kept for
  comparison;
- sampled-data implementation at the fixed step ``dt``: at each ``t_k`` the controller is
  evaluated once, ``p2`` is held over the step (zero-order hold, so the amplitude and rate
  bounds hold exactly at every step), the controller state advances by one Euler step of its
  continuous laws (a discrete-time realisation at ``1/dt`` Hz) and the plant by one RK4 step.

The rate bound is enforced on the held command as ``|p2_k - p2_{k-1}| <= rate_max dt``: the
admissible box at step ``k`` is ``[max(0, p2_{k-1} - rate_max dt), min(p2_max, p2_{k-1} +
rate_max dt)]`` (the sampled counterpart of Sigma(u, w) of (2.70)-(2.72)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from refswarm.agents.control.position import PositionLoopGains, attitude_targets
from refswarm.agents.control.quadrotor import (
    QuadrotorController,
    QuadrotorControllerDesign,
    SingularAttitude,
    theta_star,
)
from refswarm.agents.control.saturation import reshape_reference
from refswarm.agents.quadrotor_tick import (
    N_INFO,
    N_STATE,
    pack_constants,
    quadrotor_steps,
    quadrotor_tick,
)
from refswarm.dynamics.quadrotor import LAMBDA, N_STATES, Quadrotor, QuadrotorParams, ned_velocity

MODES = ("reshape", "reshape-exact", "clip", "none")


@dataclass(frozen=True)
class Setpoint:
    """What the vehicle is asked to do at one step: NED position/velocity/acceleration, yaw.

    This is what a team reference or a MAVLink ``SET_POSITION_TARGET_LOCAL_NED`` provides.
    """

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "acceleration"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (3,) or not math.isfinite(float(arr.sum())):
                raise ValueError(f"setpoint {name} must be 3 finite NED components")
            object.__setattr__(self, name, arr)
        if not math.isfinite(self.yaw):
            raise ValueError("setpoint yaw must be finite")


@dataclass(frozen=True)
class PwmLimits:
    """Squared-PWM bounds: ``0 <= p2_i <= p2_max`` and ``|dp2_i/dt| <= rate_max`` [1/s].

    ``p2_max = 1`` reads PWM as normalised to [0, 1] (docs/ch03-quadrotor.md §1.6: 200 N per rotor).
    """

    p2_max: float = 1.0
    rate_max: float = 10.0
    mode: str = "reshape"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"PWM-limit mode must be one of {MODES}, got {self.mode!r}")
        if not (self.p2_max > 0.0 and self.rate_max > 0.0):
            raise ValueError("p2_max and rate_max must be positive")


@dataclass(frozen=True)
class FlyableConfig:
    """Everything the flyable vehicle's controller knows: nominal model, gains, limits, step."""

    model: QuadrotorParams
    design: QuadrotorControllerDesign
    limits: PwmLimits
    position: PositionLoopGains
    dt: float


def flyable_configuration(
    model: QuadrotorParams | None = None,
    dt: float = 0.005,
    limits: PwmLimits | None = None,
    position: PositionLoopGains | None = None,
) -> FlyableConfig:
    """The documented flyable tuning (convention P; the Section 3.4 vehicle by default).

    Gains (all diagonal; channel order ``phi, theta, psi, z``):

    - reference (R12): ``zeta = 1``; ``omega_0 = 8`` rad/s for the angles, 2 rad/s for the
      altitude; input lag ``T_r = 0.05`` s.  The example's ``omega_0 = 10.2`` with
      ``A_rm = 38.8`` has a 36 1/s pole whose altitude transient needs ~3,300 N (docs/ch03-quadrotor.md §5.4);
      these values keep a 1 m altitude step at a few m/s^2 and the attitude loop about 5x faster
      than the position loop (docs/ch03-quadrotor.md §6 time-scale separation);
    - ``G1 = G2 = diag(10, 10, 10, 20)``, ``G3 = 10 I4``: the printed 10 except a stiffer altitude
      channel, which keeps the sag of a 30 % heavier vehicle at hover below 1 cm (0.7 cm;
      2.1 cm with 10); ``T1 = T2 = 0.01`` s (docs/ch03-quadrotor.md §5.2);
    - ``k_sz = -1`` (sign rule of spec M4 for P; the scaled altitude is the altitude);
    - learning rates ``Gamma1 = I8`` (as printed),
      ``Gamma2 = 1e-7 I12``: the printed ``Gamma2 = I12`` gives
      an adaptive mode of >= 8e3 rad/s at hover (docs/ch03-quadrotor.md §5.4) which no 500 Hz controller can
      sample; 1e-7 puts it near 50 rad/s; ``sigma1 = sigma2 = 0`` (the ``sigma ||e||^2`` form
      pulls estimates to zero, not to the prior);
    - ``Theta(0) = Theta^*`` of the NOMINAL model (the plant may differ);
    - ``dt = 5`` ms (a 200 Hz controller; divides a 10 ms team-reference step).  2 ms tracks
      the same to within 1 mm but costs 2.5x the computation.
    """
    model = QuadrotorParams(convention="P") if model is None else model
    if model.convention != "P":
        raise ValueError("the flyable configuration uses convention P (thrust up, p2 >= 0)")
    design = QuadrotorControllerDesign(
        k_sz=-1.0,
        omega0=np.array([8.0, 8.0, 8.0, 2.0]),
        A_rm=np.array([16.0, 16.0, 16.0, 4.0]),
        T_r=np.full(4, 0.05),
        G1=np.array([10.0, 10.0, 10.0, 20.0]),
        G2=np.array([10.0, 10.0, 10.0, 20.0]),
        G3=np.full(4, 10.0),
        T1=np.full(4, 0.01),
        T2=np.full(8, 0.01),
        Gamma1=np.ones(8),
        Gamma2=np.full(12, 1e-7),
        sigma1=0.0,
        sigma2=0.0,
        cos_min=0.2,
        g=model.g,
    )
    return FlyableConfig(
        model=model,
        design=design,
        limits=PwmLimits() if limits is None else limits,
        position=PositionLoopGains(g=model.g) if position is None else position,
        dt=float(dt),
    )


@dataclass
class StepInfo:
    """What happened at one step: held command, whether it was limited, reference input, tilt."""

    p2: np.ndarray
    p2_desired: np.ndarray
    limited: bool
    r_s: np.ndarray
    tilt: float
    scale: float = 1.0
    fallback: bool = False
    #: the controller's own command at ``r_s`` before the final clamp (None: equals ``p2``)
    p2_commanded: np.ndarray | None = None


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class FlyableQuadrotor:
    """A quadrotor with the flyable controller: one object, one explicit state vector.

    State ``z = [x (16 plant states), x_c (controller, R12: 104), p2 (held command, 4)]``.

    Parameters
    ----------
    config : FlyableConfig
        What the controller knows (nominal model, gains, limits, step).
    plant : Quadrotor
        The TRUE vehicle (may differ from ``config.model``, e.g. :func:`perturbed`).
    x0 : ndarray (16,)
        Initial plant state.  The reference starts at this state (angles, altitude and their
        rates), the DSC filters at their targets, the held command at the PWM^2 that the
        actuator state ``taubar(0)`` corresponds to (clipped to the box).
    t0 : float
        Initial time.

    Notes
    -----
    Use from a mission loop: build once, then call :meth:`step` every ``config.dt`` with the
    current :class:`Setpoint` (a team reference sampled at that time, or the latest MAVLink
    position target held); read :attr:`x`, :attr:`p2` and :attr:`t`.  The whole state is the
    flat vector :attr:`state` (copy it to checkpoint, assign it to rewind).
    """

    def __init__(
        self,
        config: FlyableConfig,
        plant: Quadrotor,
        x0: np.ndarray,
        t0: float = 0.0,
        compiled: bool = True,
    ) -> None:
        self.config = config
        self.plant = plant
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (N_STATES,) or not np.all(np.isfinite(x0)):
            raise ValueError("x0 must be 16 finite plant states")
        design = config.design
        th1, th2 = theta_star(config.model, design.k_sz)
        self.controller = QuadrotorController(design, th1, th2)
        self.dt = config.dt
        self.t = float(t0)
        n = N_STATES
        nc = self.controller.n_states
        self.i_ctrl = slice(n, n + nc)
        self.i_p2 = slice(n + nc, n + nc + 4)
        self.n_states = n + nc + 4
        eta_rates = self._euler_rates(x0)
        xref0 = np.array([x0[3], x0[4], x0[5], x0[2]])
        dxref0 = eta_rates
        xc0 = self.controller.initial_state(x0, xref0, dxref0)
        m = config.model
        # the command that holds taubar(0) at steady state (3.12), in the nominal model
        p2_0 = LAMBDA @ (x0[12:16] / (m.gm**2 * np.diag(m.B_mix)))
        p2_0 = np.clip(p2_0, 0.0, config.limits.p2_max)
        self.state = np.concatenate([x0, xc0, p2_0])
        self._box = config.limits.rate_max * self.dt
        self.compiled = bool(compiled)
        self._packed_for: tuple | None = None
        self._sp = np.empty(10)
        self._info = np.empty(N_INFO)

    @staticmethod
    def _euler_rates(x: np.ndarray) -> np.ndarray:
        """``[dphi, dtheta, dpsi, dz]/dt`` from (3.4) and (3.7): the reference's initial rates."""
        sf, cf = math.sin(x[3]), math.cos(x[3])
        st, ct = math.sin(x[4]), math.cos(x[4])
        p, q, r = x[9], x[10], x[11]
        u, v, w = x[6], x[7], x[8]
        dphi = p + (q * sf + r * cf) * st / ct
        dth = q * cf - r * sf
        dpsi = (q * sf + r * cf) / ct
        dz = -st * u + sf * ct * v + cf * ct * w
        return np.array([dphi, dth, dpsi, dz])

    # ------------------------------------------------------------------ views
    @property
    def x(self) -> np.ndarray:
        """Plant state (16,)."""
        return self.state[:N_STATES]

    @property
    def p2(self) -> np.ndarray:
        """Held squared-PWM command (4,)."""
        return self.state[self.i_p2]

    def ned_velocity(self) -> np.ndarray:
        """NED velocity ``J_1 nu_1`` (3.4) of the plant."""
        return ned_velocity(self.x)

    # ------------------------------------------------------------------ the control law
    def reference_input(self, z: np.ndarray, sp: Setpoint) -> tuple[np.ndarray, float]:
        """Desired reference input ``r_s,d = [phi_c, theta_c, psi_d, z_d]`` (E2) and the tilt."""
        X = z[: N_STATES + 3].tolist()
        sf, cf = math.sin(X[3]), math.cos(X[3])
        st, ct = math.sin(X[4]), math.cos(X[4])
        sp_, cp = math.sin(X[5]), math.cos(X[5])
        u, v, w = X[6], X[7], X[8]
        vel = (  # NED velocity J_1 nu_1 (3.4)
            ct * cp * u + (sf * st * cp - cf * sp_) * v + (cf * st * cp + sf * sp_) * w,
            ct * sp_ * u + (sf * st * sp_ + cf * cp) * v + (cf * st * sp_ - sf * cp) * w,
            -st * u + sf * ct * v + cf * ct * w,
        )
        phi_c, theta_c, tilt = attitude_targets(
            self.config.position, X[0:3], vel, X[5], sp.position, sp.velocity, sp.acceleration
        )
        psi_ref = X[N_STATES + 2]  # x_ref[2], the reference yaw
        psi_d = psi_ref + _wrap(
            sp.yaw - psi_ref
        )  # docs/ch03-quadrotor.md §7.12: no jump across +-pi
        return np.array([phi_c, theta_c, psi_d, sp.position[2]]), tilt

    def command(self, z: np.ndarray, sp: Setpoint) -> tuple[np.ndarray, np.ndarray, StepInfo]:
        """Controller evaluation at one sample: ``(dx_c/dt, p2, info)``.

        The desired command ``p2* = h0 + H1 r_s,d`` is limited to the admissible box; with
        ``mode="reshape"`` the reference input is recomputed (module docstring) so that the
        controller produces exactly the limited command.  The affine map ``(h0, H1)`` is
        formed only at samples where ``p2*`` leaves the box.
        """
        ctrl = self.controller
        lim = self.config.limits
        x = z[:N_STATES]
        xc = z[self.i_ctrl]
        rs_d, tilt = self.reference_input(z, sp)
        dxc_d, p2_star, sample = ctrl.evaluate_cached(xc, x, rs_d)
        if lim.mode == "none":
            return dxc_d, p2_star, StepInfo(p2_star, p2_star, False, rs_d, tilt)
        # amplitude and rate box of this sample (sampled Sigma of (2.70)-(2.72))
        box = self._box
        top = lim.p2_max
        prev = z[self.i_p2].tolist()
        lo_l = [max(a - box, 0.0) for a in prev]
        hi_l = [min(a + box, top) for a in prev]
        ps = p2_star.tolist()
        inside = all(lo_l[i] <= ps[i] <= hi_l[i] for i in range(4))
        rs = rs_d
        scale = 1.0
        fallback = False
        if inside:  # the common case: the affine map is not needed
            return dxc_d, p2_star, StepInfo(p2_star, p2_star, False, rs_d, tilt)
        h0, H1 = ctrl.affine_map(xc, sample)
        if lim.mode == "reshape":
            lo, hi = np.array(lo_l), np.array(hi_l)
            # Scale the change of the reference input back toward u_r (where the input lag is
            # at rest) until the affine command fits the box: r_s = u_r + lam (r_s,d - u_r).
            u_r = xc[8:12]
            p2_a = h0 + H1 @ u_r
            if np.all(p2_a >= lo) and np.all(p2_a <= hi):
                dp = p2_star - p2_a
                lam = 1.0
                for i in range(4):
                    if dp[i] > 0.0 and p2_star[i] > hi[i]:
                        lam = min(lam, (hi[i] - p2_a[i]) / dp[i])
                    elif dp[i] < 0.0 and p2_star[i] < lo[i]:
                        lam = min(lam, (lo[i] - p2_a[i]) / dp[i])
                scale = max(lam, 0.0)
                rs = u_r + scale * (rs_d - u_r)
            else:
                # the state-dependent part alone leaves the box: from u_r, invert exactly onto
                # the nearest admissible command (2.73), so that the applied command is still
                # the controller's own; if H1 is singular, hold u_r and clip
                scale = 0.0
                fallback = True
                target = np.minimum(np.maximum(p2_a, lo), hi)
                try:
                    rs = u_r + np.linalg.solve(H1, target - p2_a)
                except np.linalg.LinAlgError:
                    rs = u_r
            p2 = np.minimum(np.maximum(h0 + H1 @ rs, lo), hi)  # clip only removes round-off
        else:
            p2 = np.minimum(np.maximum(p2_star, lo_l), hi_l)
            if lim.mode == "reshape-exact":
                # docs/ch03-quadrotor.md §3.10 as written: exact inverse (2.73) onto the clipped command
                try:
                    rs = reshape_reference(rs_d, p2_star, p2, np.linalg.inv(H1))
                except np.linalg.LinAlgError:  # H1 singular: plain clipping
                    fallback = True
        dxc, p2_lin = ctrl.evaluate_with(xc, x, rs, sample)
        return dxc, p2, StepInfo(p2, p2_star, True, rs, tilt, scale, fallback, p2_lin)

    def derivative(self, z: np.ndarray, sp: Setpoint) -> np.ndarray:
        """Rate of the full state at a sample: plant under the limited command, controller laws.

        The held-command block has zero rate (it changes only at samples).
        """
        dxc, p2, _info = self.command(z, sp)
        out = np.zeros_like(z)
        out[:N_STATES] = self.plant.derivative(0.0, z[:N_STATES], p2)
        out[self.i_ctrl] = dxc
        return out

    def step(self, sp: Setpoint) -> StepInfo:
        """Advance ``dt``: sample, hold ``p2``, Euler for the controller, RK4 for the plant.

        Runs the compiled :func:`refswarm.agents.quadrotor_tick.quadrotor_tick` (or
        :meth:`step_numpy`, its oracle, when built with ``compiled=False``).
        """
        if not self.compiled:
            return self.step_numpy(sp)
        buf = self._sp
        buf[0:3] = sp.position
        buf[3:6] = sp.velocity
        buf[6:9] = sp.acceleration
        buf[9] = sp.yaw
        info = self.advance(buf)
        p2 = self.state[self.i_p2].copy()
        limited = info[1] != 0.0
        return StepInfo(
            p2, info[5:9].copy(), limited, info[9:13].copy(), float(info[2]), float(info[3]),
            info[4] != 0.0, info[13:17].copy() if limited else None,
        )  # fmt: skip

    def advance(self, sp: np.ndarray) -> np.ndarray:
        """The compiled step from a packed setpoint ``[p (3), v (3), a (3), yaw]`` (NED).

        Returns the kernel's info row (reused by the next call): ``[status, limited, tilt,
        scale, fallback, p2* (4), r_s (4), p2 commanded before the final clamp (4)]``.
        """
        qc = self._constants()
        new = np.empty(N_STATE)
        info = self._info
        quadrotor_tick(self.state, sp, qc, new, info)
        self._check(info)
        self.state = new
        self.t = self.t + self.dt
        return info

    def advance_steps(self, rows: np.ndarray, m: int, stats: np.ndarray) -> None:
        """``m`` compiled steps in one call (:func:`refswarm.agents.quadrotor_tick.
        quadrotor_steps`): the setpoint ``rows = [p, v, a, j (NED, 3 each), yaw]`` advanced by
        its own derivatives over the steps, ``stats`` (8 floats) the command statistics there
        described, updated in place.  On a failure the steps done are kept and it raises as
        :meth:`step` does."""
        qc = self._constants()
        z = self.state.copy()
        info = self._info
        quadrotor_steps(z, rows, qc, int(m), stats, info)
        for _ in range(int(stats[7])):
            self.t = self.t + self.dt
        self.state = z
        self._check(info)

    def _constants(self) -> np.ndarray:
        """The kernel's constants, repacked when a caller replaced the config (apply_gains)."""
        packed = self._packed_for
        if packed is None or packed[0] is not self.config or packed[1] is not self.plant:
            self._qc = pack_constants(self.controller, self.config, self.plant, self._box, self.dt)
            self._packed_for = (self.config, self.plant)
        z = self.state
        if z.dtype != np.float64 or not z.flags.c_contiguous:  # assigned by a caller
            self.state = np.ascontiguousarray(z, dtype=float)
        return self._qc

    def _check(self, info: np.ndarray) -> None:
        if info[0] == 0.0:
            return
        from refswarm.dynamics.integrate import SimulationDiverged

        if info[0] == 1.0:
            raise SingularAttitude(float("nan"), f"|cos(phi) cos(theta)| = {info[2]:.3g}")
        raise SimulationDiverged(self.t + self.dt, "flyable quadrotor state became non-finite")

    def step_numpy(self, sp: Setpoint) -> StepInfo:
        """:meth:`step` in numpy: the general form and the compiled kernel's test oracle."""
        z = self.state
        dt = self.dt
        dxc, p2, info = self.command(z, sp)
        t = self.t
        new = np.concatenate(
            (self.plant.step_held(z[:N_STATES], p2, dt), z[self.i_ctrl] + dt * dxc, p2)
        )
        if not math.isfinite(float(new.sum())):  # NaN or inf anywhere (or overflow)
            from refswarm.dynamics.integrate import SimulationDiverged

            raise SimulationDiverged(t + dt, "flyable quadrotor state became non-finite")
        self.state = new
        self.t = t + dt
        return info
