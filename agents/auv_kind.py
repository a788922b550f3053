"""The ``auv`` vehicle kind: SQUID-2 with the Section 6.4 indirect adaptive law.

The plant is :class:`refswarm.dynamics.marine.MarineVehicle` (true parameters: SQUID-2, l = 1, each
mass/damping parameter scaled by a seeded factor within ``+-perturbation``); the controller
(:class:`refswarm.agents.control.marine_indirect.IndirectAdaptive`) knows none of them (Theta1(0) = 0,
Theta2v(0) of (6.52) with theta22(0) = +0.1) and limits ``|tau_i|`` through the reference
input (docs/ch05-06-marine.md §9.6).

Tracking the team reference: the vehicle's tracked setpoint ``(p, v, a)`` is the desired
trajectory ``x_d`` of the reference system (4.7), driven by (6.53)
``r_s = omega0^{-2}(a + 2 zeta omega0 v + omega0^2 p)`` held over each tick.  The controlled
point is ``p_a = p_cg + a_off [cos psi, sin psi]``, ``a_off`` ahead of the centre of gravity
(Chapter 5: (e_d, beta) = (a, 0) iff p_a = x_r1), so ``position()`` and ``velocity()`` report
``p_a`` and its velocity; the centre of gravity is ``a_off`` (default 1 m) behind it.
With 0.4 m the bundled target-detection mission failed: investigators nearly stopped at the
target must reverse, and the small margin over a_s gives the saturated yaw oscillation of
docs/ch05-06-marine.md §9.5.

The vehicle starts on its reference: heading along ``v0`` (North if at rest), surge ``|v0|``,
``x_r(0) = [p0, v0]``, so ``e_d(0) = a_off`` and ``beta(0) = e2_hat(0) = 0``.

Options (unknown names raise ``ValueError``): ``a_off`` (m, must exceed the vehicle's
``a_s = m5/m4``, 0.196 for nominal SQUID-2), ``tau1_max``, ``tau2_max`` (N, N m),
``omega0``, ``zeta`` (reference system), ``substeps`` (RK4 steps per reference tick),
``perturbation`` and ``seed`` (the true vehicle), ``l`` (rudder arm).
"""

from __future__ import annotations

import math

import numpy as np

from refswarm.agents.auv_tick import auv_tick
from refswarm.agents.control.marine_indirect import IndirectAdaptive, IndirectGains
from refswarm.agents.marine_loop import MarineLoop
from refswarm.agents.vehicle_kinds import Setpoint, _take, register_kind
from refswarm.dynamics.integrate import SimulationDiverged
from refswarm.dynamics.marine import MarineVehicle, perturbed, squid2

AUV_DEFAULTS = dict(
    a_off=1.0,
    tau1_max=30.0,
    tau2_max=30.0,
    omega0=0.7,
    zeta=1.2,
    substeps=1,
    perturbation=0.1,
    seed=0,
    l=1.0,
)


#: round-off allowed on the law's own command at the reshaped input, relative to tau_max
TAU_TOL = 1e-9


class _ObservedLaw:
    """The 6.4 law with its own command observed before the clamp (docs/ch05-06-marine.md §9.6).

    When the clip acts, the law is evaluated again at the reshaped reference input ``r_s`` it
    returned: the exact inverse makes that command the clipped one, so its excess over
    ``tau_max`` is round-off.  ``excess`` keeps the largest excess since it was reset.
    """

    def __init__(self, law: IndirectAdaptive, tau_max: tuple[float, float]) -> None:
        self.law = law
        self.ref = law.ref
        self.n_states = law.n_states
        self.tau_max = tau_max
        self.excess = 0.0

    def initial_state(self) -> np.ndarray:
        return self.law.initial_state()

    def control(self, t, x, xr, rs_d, xc, log=False):
        res = self.law.control(t, x, xr, rs_d, xc, log)
        tau1, tau2, rs1, rs2 = res[:4]
        if abs(tau1) >= self.tau_max[0] or abs(tau2) >= self.tau_max[1]:  # the clip acted
            own = self.law.control(t, x, xr, (rs1, rs2), xc, True)[5]
            tau1, tau2 = own["tau1_star"], own["tau2_star"]
        e = max(abs(tau1) / self.tau_max[0], abs(tau2) / self.tau_max[1]) - 1.0
        if e > self.excess:
            self.excess = e
        return res


class AuvMover:
    """One SQUID-2 vehicle and its 6.4 controller; ``step`` advances one reference tick."""

    def __init__(self, dim: int, p0: np.ndarray, v0: np.ndarray, options: dict) -> None:
        if dim != 2:
            raise ValueError("auv: the marine vehicle is planar (dim must be 2)")
        o = _take(options, AUV_DEFAULTS, "auv")
        self.dim = 2
        self.substeps = int(o["substeps"])
        if self.substeps < 1:
            raise ValueError("auv: substeps must be >= 1")
        true = squid2(float(o["l"]))
        if float(o["perturbation"]) > 0:
            true = perturbed(true, float(o["perturbation"]), int(o["seed"]))
        self.a = a = float(o["a_off"])
        if not a > true.a_s * 1.05:
            raise ValueError(
                f"auv: a_off = {a:g} must exceed the vehicle's a_s = {true.a_s:.3f} (Sec. 5.3)"
            )
        gains = IndirectGains(
            a=a,
            omega0=float(o["omega0"]),
            zeta=float(o["zeta"]),
            tau_max=(float(o["tau1_max"]), float(o["tau2_max"])),
        )
        speed = float(np.hypot(*v0))
        psi0 = math.atan2(v0[1], v0[0]) if speed > 1e-9 else 0.0
        cg = p0 - a * np.array([math.cos(psi0), math.sin(psi0)])
        ctl = _ObservedLaw(IndirectAdaptive(gains, nu0=(speed, 0.0, 0.0)), gains.tau_max)
        self._held = (float(p0[0]), float(p0[1]), float(v0[0]), float(v0[1]), 0.0, 0.0)
        self.loop = MarineLoop(
            MarineVehicle(true),
            ctl,
            lambda t: self._held,
            np.array([cg[0], cg[1], psi0, speed, 0.0, 0.0]),
            np.array([p0[0], p0[1], v0[0], v0[1]]),
        )
        self.true_params = true
        self.z = self.loop.z0.copy()
        self._tau: np.ndarray | None = None
        self._law = ctl
        # steps in which the law's own command left |tau_i| <= tau_max (1 + TAU_TOL)
        self.saturation_violations = 0
        self.tau_excess_max = 0.0  # the largest relative excess seen (round-off: < 0 or ~1e-16)
        self._pack()

    def position(self) -> np.ndarray:
        x, y, psi = self.z[0:3]
        return np.array([x + self.a * math.cos(psi), y + self.a * math.sin(psi)])

    def velocity(self) -> np.ndarray:
        psi, u, v, r = self.z[2:6]
        c, s = math.cos(psi), math.sin(psi)
        vb = v + self.a * r
        return np.array([c * u - s * vb, s * u + c * vb])

    def control(self) -> np.ndarray:
        """The applied ``tau = [tau1, tau2]`` at the current state (evaluated on demand)."""
        if self._tau is None:
            out = self.loop.rhs(0.0, self.z, log=True)
            self._tau = np.array([out["tau1"], out["tau2"]])
        return self._tau

    def state(self) -> np.ndarray:
        """``[x, y, psi, u, v, r]`` of the centre of gravity."""
        return self.z[0:6].copy()

    def _pack(self) -> None:
        """Constants of the compiled tick (:mod:`refswarm.agents.auv_tick`)."""
        law = self._law.law
        g = law.gains
        if g.variant != "exact" or g.projection != "component":
            raise ValueError("auv: the compiled tick runs the exact law with component projection")
        self._lp = np.array(
            [g.a, g.g1, g.g2, g.g_nu, g.gamma1, g.gamma2, g.omega0, g.zeta, *self._law.tau_max,
             g.c_t, law._rho_i, law._rho_o, 1.0],
        )  # fmt: skip
        veh = self.loop.vehicle
        self._th = np.array([*veh._th1[0], *veh._th1[1], *veh._th1[2], *veh._th2], dtype=float)

    def step(self, sp: Setpoint, dt_ref: float, end: Setpoint | None = None) -> None:
        """Advance one tick tracking ``sp`` (zero-order hold of p, v, a): the compiled
        :func:`refswarm.agents.auv_tick.auv_tick`."""
        self._held = (
            float(sp.p[0]),
            float(sp.p[1]),
            float(sp.v[0]),
            float(sp.v[1]),
            float(sp.a[0]),
            float(sp.a[1]),
        )
        z = self.z.copy()
        out = np.array([self.tau_excess_max, 0.0, 0.0, 0.0, self.saturation_violations, TAU_TOL])
        auv_tick(z, np.array(self._held), self._lp, self._th, dt_ref / self.substeps,
                 self.substeps, out)  # fmt: skip
        self.tau_excess_max = float(out[0])
        self.saturation_violations = int(out[4])
        if out[3] == 1.0:
            raise SimulationDiverged(0.0, "auv: singular tracking error or input map")
        if out[3] != 0.0:
            raise FloatingPointError("auv closed loop diverged")
        self.z = z
        self._tau = np.array([out[1], out[2]])


@register_kind("auv")
def _auv(dim: int, p0, v0, options: dict) -> AuvMover:
    return AuvMover(dim, p0, v0, options)
