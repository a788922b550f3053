"""Section 6.4 (Theorem 6.4.1): indirect adaptive control with a partial-state predictor.

Predictor (6.33) ``dnu_hat/dt = Theta1 phi1(nu) + tau_d Theta2v + u_p``, prediction error
``e_nu = nu - nu_hat`` (6.34), predicted velocity error (6.36)
``e2_hat = phi0(nu_hat) - q2_des`` with ``phi0(nu') = J_s^T(psi) x_r2 + B_e(e1) nu'``
(AMB-16), predictor input (6.40) ``u_p = B_e^T J_s(beta) gamma + G_nu e_nu`` and control (6.41)::

    tau = (B_e Theta2)^{-1}(-B_e(Theta1 phi1 + u_p) - F - phi2 - r_hat S phi0(nu)
                            - J_s(beta) gamma - G2 e2_hat)

with the exact reading of the lost hats (AMB-17): ``r_hat = nu_hat[2]`` multiplies
``S phi0(nu)`` and ``phi2 = -dq2_des/dt`` uses the true ``q2 = phi0(nu)``; then (6.44)
``de2_hat/dt = -J_s(beta) gamma - G2 e2_hat`` holds exactly (also while saturated, docs/ch05-06-marine.md §9.6).
``variant="literal"`` uses ``r S phi0(nu_hat)`` and ``phi2`` along ``phi0(nu_hat)``.

Updates (6.42)-(6.43): ``dTheta1/dt = e_nu phi1^T Gamma1``, ``dTheta2v/dt = Gamma2 tau_d e_nu``
(Gamma2 a scalar, AMB-18), with the projection (6.49)-(6.51) applied per component with the
printed radii swapped (DECIDE-9, AMB-19): each ``theta2i`` stays in
``[c_t - rho_o, c_t + rho_o] = [0.001, 19.999]``, so ``lambda1 = -theta21 < 0``.
``projection="ball"`` is the literal (6.49) ball with the printed radii, ``"none"`` disables it
(both fail, AC-C8).

Controller state (36): ``[nu_hat (3), Theta1 row-major (30), Theta2v (3)]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from operator import mul

import numpy as np

from refswarm.agents.control.marine_common import (
    ReferenceParams,
    geometry,
    inv2,
    phi2,
    saturate,
)
from refswarm.dynamics.marine import phi1_list


@dataclass(frozen=True)
class IndirectGains:
    """Section 6.4 example gains (defaults), a, reference and tau limits (DECIDE-14)."""

    a: float = 0.2
    g1: float = 10.0
    g2: float = 0.1
    g_nu: float = 10.0
    gamma1: float = 0.3
    gamma2: float = 0.3
    omega0: float = 0.7
    zeta: float = 1.2
    tau_max: tuple[float, float] | None = (30.0, 30.0)
    c_t: float = 10.0
    projection: str = "component"  # "component" | "ball" | "none"
    variant: str = "exact"  # "exact" | "literal" (AMB-17)

    def __post_init__(self) -> None:
        if self.projection not in ("component", "ball", "none"):
            raise ValueError(f"unknown projection {self.projection!r}")
        if self.variant not in ("exact", "literal"):
            raise ValueError(f"unknown variant {self.variant!r}")
        for name in ("a", "g1", "g2", "g_nu", "gamma1", "gamma2", "c_t"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"indirect adaptive gain {name} must be positive")


#: Theta2v(0) of (6.52) with theta22(0) = +0.1 (AMB-20); the printed value is -0.1.
THETA2V_0 = (0.13, 0.1, 0.1)
THETA2V_0_PRINTED = (0.13, -0.1, 0.1)


class IndirectAdaptive:
    """Theorem 6.4.1 law with predictor, projection and saturation through ``r_s``."""

    n_states = 36

    def __init__(
        self,
        gains: IndirectGains = IndirectGains(),
        theta1_0: np.ndarray | None = None,
        theta2v_0=THETA2V_0,
        nu0=(0.0, 0.0, 0.0),
    ) -> None:
        self.gains = gains
        self.ref = ReferenceParams(gains.omega0, gains.zeta)
        self.theta1_0 = np.zeros((3, 10)) if theta1_0 is None else np.asarray(theta1_0, float)
        self.theta2v_0 = np.asarray(theta2v_0, float)
        self.nu0 = np.asarray(nu0, float)  # nu_hat(0) = nu0 (AMB-28)
        c = gains.c_t
        if gains.projection == "component":
            self._rho_i, self._rho_o = c - 2e-3, c - 1e-3
        else:  # literal order r_ti = c - 1e-3 > r_to = c - 2e-3 (AMB-19)
            self._rho_i, self._rho_o = c - 1e-3, c - 2e-3

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.nu0, self.theta1_0.ravel(), self.theta2v_0])

    def _project(self, th: list[float], zeta: list[float]) -> list[float]:
        g = self.gains
        if g.projection == "none":
            return zeta
        c, ri2, ro2 = g.c_t, self._rho_i**2, self._rho_o**2
        if g.projection == "component":  # (6.49)-(6.51) per component (DECIDE-9)
            out = []
            for ti, zi in zip(th, zeta, strict=False):
                f = ((ti - c) ** 2 - ri2) / (ro2 - ri2)
                fp = 2.0 * (ti - c) / (ro2 - ri2)
                out.append(zi * (1.0 - f) if (f >= 0.0 and fp * zi > 0.0) else zi)
            return out
        d = [ti - c for ti in th]  # literal ball (6.49)-(6.51)
        f = (sum(x * x for x in d) - ri2) / (ro2 - ri2)
        fp = [2.0 * x / (ro2 - ri2) for x in d]
        fz = sum(x * y for x, y in zip(fp, zeta, strict=False))
        if f >= 0.0 and fz > 0.0:
            n2 = sum(x * x for x in fp)
            return [zi - x * fz / n2 * f for zi, x in zip(zeta, fp, strict=False)]
        return zeta

    def control(self, t, x, xr, rs_d, xc, log=False):
        g = self.gains
        px, py, psi, u, v, r = x
        nh = xc[0:3]
        th1 = xc[3:33]
        t21, t22, t23 = xc[33:36]
        gm = geometry(px, py, psi, u, v, r, xr, rs_d, self.ref, g.a, g.g1, t)
        ed, cb, sb = gm.ed, gm.cb, gm.sb
        ph = phi1_list(u, v, r)
        ev0, ev1, ev2 = u - nh[0], v - nh[1], r - nh[2]
        # phi0(nu_hat) = phi0(nu) - B_e e_nu (6.37)
        p0h1 = gm.q1 + ev0 - ed * sb * ev2
        p0h2 = gm.q2 + ev1 + ed * cb * ev2
        e2h1, e2h2 = p0h1 - gm.q2d1, p0h2 - gm.q2d2
        up0 = -gm.jg1 + g.g_nu * ev0
        up1 = -gm.jg2 + g.g_nu * ev1
        up2 = ed * sb * gm.jg1 - ed * cb * gm.jg2 + g.g_nu * ev2
        t1p = [sum(map(mul, th1[10 * i : 10 * i + 10], ph)) for i in range(3)]  # Theta1 phi1
        h0, h1, h2 = t1p[0] + up0, t1p[1] + up1, t1p[2] + up2
        beh1 = -h0 + ed * sb * h2
        beh2 = -h1 - ed * cb * h2
        if g.variant == "exact":
            rh = nh[2]
            rsp1, rsp2 = rh * gm.q2, -rh * gm.q1  # r_hat S phi0(nu)
            p21, p22 = phi2(gm, g.g1, gm.q1, gm.q2)
        else:
            rsp1, rsp2 = r * p0h2, -r * p0h1  # r S phi0(nu_hat)
            p21, p22 = phi2(gm, g.g1, p0h1, p0h2)
        rest1 = -beh1 - p21 - rsp1 - gm.jg1 - g.g2 * e2h1
        rest2 = -beh2 - p22 - rsp2 - gm.jg2 - g.g2 * e2h2
        # B_e Theta2 with the (1,2) sign of (6.48) corrected (AMB-7)
        b11, b12, b21, b22 = -t21, ed * sb * t23, 0.0, -t22 - ed * cb * t23
        i11, i12, i21, i22 = inv2(b11, b12, b21, b22, t)
        f1, f2 = gm.f1, gm.f2
        tau_s = (i11 * (rest1 - f1) + i12 * (rest2 - f2), i21 * (rest1 - f1) + i22 * (rest2 - f2))
        a_mat = (i11, i12, i21, i22)
        tau1, tau2, rs1, rs2, _, _, sat = saturate(tau_s, a_mat, gm, self.ref, g.tau_max)
        dnh = [
            t1p[0] + t21 * tau1 + up0,
            t1p[1] + t22 * tau2 + up1,
            t1p[2] + t23 * tau2 + up2,
        ]
        gp = [g.gamma1 * pj for pj in ph]
        dth1 = [e * pj for e in (ev0, ev1, ev2) for pj in gp]
        zeta = [g.gamma2 * tau1 * ev0, g.gamma2 * tau2 * ev1, g.gamma2 * tau2 * ev2]
        dth2 = self._project([t21, t22, t23], zeta)
        dxc = dnh + dth1 + dth2
        out = None
        if log:
            out = {
                "e_d": ed,
                "beta": float(np.angle(np.exp(1j * gm.beta))),
                "e2_hat1": e2h1,
                "e2_hat2": e2h2,
                "e_nu": float(np.sqrt(ev0 * ev0 + ev1 * ev1 + ev2 * ev2)),
                "u_hat": nh[0],
                "v_hat": nh[1],
                "r_hat": nh[2],
                "theta21": t21,
                "theta22": t22,
                "theta23": t23,
                "lambda1": b11,
                "lambda2": b22,
                "tau1_star": tau_s[0],
                "tau2_star": tau_s[1],
                "saturated": float(sat),
                # (6.44) right-hand side, for the identity check (AC-C6)
                "e2h_dot_cl1": -gm.jg1 - g.g2 * e2h1,
                "e2h_dot_cl2": -gm.jg2 - g.g2 * e2h2,
            }
        return tau1, tau2, rs1, rs2, dxc, out
