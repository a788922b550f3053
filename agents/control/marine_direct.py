"""Known-parameter and direct adaptive tracking laws of Chapters 5-6.

- :class:`Chapter5Law`: (5.17), the known-model law, with ``dq2_des/dt`` of (5.14) sign-fixed
  (AMB-6).  ``placement="ch5"`` is (5.17) (``+ e2 + G2^{-1} J_s gamma``); ``"6.4"`` is the
  Section 6.4 placement (``+ G2 e2 + J_s gamma``), which avoids the singular curve in the
  Section 6.4 circle scenario (docs/ch05-06-marine.md §4.5, §12.4).
- :class:`DirectAdaptive`: Section 6.2, Algorithm A, (6.10)-(6.13) = Theorem 4.3.2 with
  ``sigma = phi1(nu)`` (an exact basis, so sigma-modification 0 by default, Remark 4.3.4).
  ``tau = -Lambda(Theta w + W sigma)``; Lambda = ``lam * I2`` with ``lam = -1`` by default
  (AMB-4: with SQUID-2 the ideal ``Theta* = (B_ea Theta2*)^{-1}`` is negative definite and the
  printed ``Lambda = I2`` diverges; ``lam = +1`` is kept as the literal option).
- :class:`DscAdaptive`: Section 6.3, Algorithm B, (6.16)-(6.29) with the filter (6.19), the
  recommended readings of (6.26) (gamma with ``-a`` (AMB-13), no extra ``r S q2`` (AMB-14),
  ``dq2_des/dt`` along the true ``q2`` (AMB-15)) and ``Lambda = diag(-1, 1)`` (AMB-4).
  ``known=True`` is the known-parameter DSC law (6.22).

All laws are ``tau = tau_0 - A F`` (A the 2x2 returned with it) so the amplitude limits act
through the reference input (docs/ch05-06-marine.md §9.6, :func:`refswarm.agents.control.marine_common.saturate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from refswarm.agents.control.marine_common import ReferenceParams, geometry, inv2, phi2, saturate
from refswarm.dynamics.marine import MarineParams, phi1_list, theta1_star, theta2v_star


@dataclass(frozen=True)
class TrackingGains:
    """a, g1 (G1 = g1 I2), g2 (G2 = g2 I2), the reference and the tau limits."""

    a: float
    g1: float = 1.0
    g2: float = 1.0
    omega0: float = 0.2
    zeta: float = 0.9
    tau_max: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("a", "g1", "g2"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"tracking gain {name} must be positive")


def _log_common(gm, e21, e22, extra: dict) -> dict:
    out = {
        "e_d": gm.ed,
        "beta": float(np.angle(np.exp(1j * gm.beta))),
        "e21": e21,
        "e22": e22,
    }
    out.update(extra)
    return out


class Chapter5Law:
    """(5.17) with the controller's model ``params`` (true or nominal); no states."""

    n_states = 0

    def __init__(self, gains: TrackingGains, params: MarineParams, placement: str = "ch5"):
        if placement not in ("ch5", "6.4"):
            raise ValueError(f"unknown gain placement {placement!r}")
        self.gains, self.placement = gains, placement
        self.ref = ReferenceParams(gains.omega0, gains.zeta)
        self._th1 = theta1_star(params).tolist()
        self._th2 = theta2v_star(params).tolist()

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def control(self, t, x, xr, rs_d, xc, log=False):
        g = self.gains
        px, py, psi, u, v, r = x
        gm = geometry(px, py, psi, u, v, r, xr, rs_d, self.ref, g.a, g.g1, t)
        ed, cb, sb = gm.ed, gm.cb, gm.sb
        e21, e22 = gm.q1 - gm.q2d1, gm.q2 - gm.q2d2
        ph = phi1_list(u, v, r)
        h = [sum(a * b for a, b in zip(row, ph, strict=False)) for row in self._th1]
        beh1 = -h[0] + ed * sb * h[2]
        beh2 = -h[1] - ed * cb * h[2]
        p21, p22 = phi2(gm, g.g1, gm.q1, gm.q2)
        if self.placement == "ch5":
            k1, k2 = e21 + gm.jg1 / g.g2, e22 + gm.jg2 / g.g2
        else:
            k1, k2 = g.g2 * e21 + gm.jg1, g.g2 * e22 + gm.jg2
        rest1 = -(r * gm.q2 + p21 + k1 + beh1)
        rest2 = -(-r * gm.q1 + p22 + k2 + beh2)
        t21, t22, t23 = self._th2
        i11, i12, i21, i22 = inv2(-t21, ed * sb * t23, 0.0, -t22 - ed * cb * t23, t)
        f1, f2 = gm.f1, gm.f2
        tau_s = (i11 * (rest1 - f1) + i12 * (rest2 - f2), i21 * (rest1 - f1) + i22 * (rest2 - f2))
        a_mat = (i11, i12, i21, i22)
        tau1, tau2, rs1, rs2, _, _, sat = saturate(tau_s, a_mat, gm, self.ref, g.tau_max)
        out = _log_common(gm, e21, e22, {"saturated": float(sat)}) if log else None
        return tau1, tau2, rs1, rs2, [], out


@dataclass(frozen=True)
class DirectInitial:
    """Theta(0) (2x2), W(0) (2x10) and the adaptation gains Gamma1 = gamma1 I2,
    Gamma2 = gamma2 I10 (AMB-11), sigma-modification sigma1, sigma2 (DECIDE-10)."""

    theta0: np.ndarray
    w0: np.ndarray
    gamma1: float
    gamma2: float
    sigma1: float = 0.0
    sigma2: float = 0.0


def sec62_initial() -> DirectInitial:
    """Section 6.2: Theta0 = 200 I2, W0 = [100 I2, 50 I2, 250 I2, I2, I2], Gamma = 10 I."""
    w0 = np.hstack([100 * np.eye(2), 50 * np.eye(2), 250 * np.eye(2), np.eye(2), np.eye(2)])
    return DirectInitial(200.0 * np.eye(2), w0, 10.0, 10.0)


def sec63_initial() -> DirectInitial:
    """Section 6.3: Theta0 = diag(15, 50), W0 of (6.32) parsed with "00" as row break
    (AMB-23), Gamma_i = I (AMB-11)."""
    w0 = np.array(
        [
            [-5, 0, -5, 0, 40, 0, 1, 0, 1, 0],
            [0, 10, 0, 10, 0, 10, 0, 1, 0, 1],
        ],
        dtype=float,
    )
    return DirectInitial(np.diag([15.0, 50.0]), w0, 1.0, 1.0)


class _DirectBase:
    def __init__(self, gains: TrackingGains, initial: DirectInitial, lam: tuple[float, float]):
        self.gains, self.init = gains, initial
        self.lam = (float(lam[0]), float(lam[1]))
        self.ref = ReferenceParams(gains.omega0, gains.zeta)

    def _adaptive_tau(self, t, gm, w_rest, e2, ph, xc):
        """``tau = -Lambda(Theta (F + w_rest) + W sigma)``, saturated; returns tau, r_s, w."""
        g, init = self.gains, self.init
        th = xc[0:4]
        wm = xc[4:24]
        l1, l2 = self.lam
        ws = [sum(wm[10 * i + j] * ph[j] for j in range(10)) for i in range(2)]
        w1, w2 = gm.f1 + w_rest[0], gm.f2 + w_rest[1]
        tau_s = (
            -l1 * (th[0] * w1 + th[1] * w2 + ws[0]),
            -l2 * (th[2] * w1 + th[3] * w2 + ws[1]),
        )
        a_mat = None
        if g.tau_max is not None:
            a_mat = np.array([[l1 * th[0], l1 * th[1]], [l2 * th[2], l2 * th[3]]])
        tau1, tau2, rs1, rs2, df1, df2, sat = saturate(tau_s, a_mat, gm, self.ref, g.tau_max)
        w1, w2 = w1 + df1, w2 + df2
        k = g.g2
        ge1, ge2 = k * e2[0], k * e2[1]
        c1, c2 = init.gamma1, init.gamma2
        s1, s2 = init.sigma1, init.sigma2
        dth = [
            c1 * ge1 * w1 - s1 * th[0],
            c1 * ge1 * w2 - s1 * th[1],
            c1 * ge2 * w1 - s1 * th[2],
            c1 * ge2 * w2 - s1 * th[3],
        ]
        dw = [
            c2 * ge * pj - s2 * wm[10 * i + j]
            for i, ge in enumerate((ge1, ge2))
            for j, pj in enumerate(ph)
        ]
        return tau1, tau2, rs1, rs2, dth + dw, sat, (w1, w2)


class DirectAdaptive(_DirectBase):
    """Section 6.2, Algorithm A (6.10)-(6.13); state ``[Theta (4), W (20)]``."""

    n_states = 24

    def __init__(self, gains: TrackingGains, initial: DirectInitial | None = None, lam=-1.0):
        super().__init__(gains, initial or sec62_initial(), (lam, lam))

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.init.theta0.ravel(), self.init.w0.ravel()])

    def control(self, t, x, xr, rs_d, xc, log=False):
        g = self.gains
        px, py, psi, u, v, r = x
        gm = geometry(px, py, psi, u, v, r, xr, rs_d, self.ref, g.a, g.g1, t)
        e2 = (gm.q1 - gm.q2d1, gm.q2 - gm.q2d2)
        p21, p22 = phi2(gm, g.g1, gm.q1, gm.q2)
        # w of (6.10) without F: -dq2des/dt + r S q2 + G2^{-1} J_s gamma + e2
        w_rest = (p21 + r * gm.q2 + gm.jg1 / g.g2 + e2[0], p22 - r * gm.q1 + gm.jg2 / g.g2 + e2[1])
        ph = phi1_list(u, v, r)
        tau1, tau2, rs1, rs2, dxc, sat, _ = self._adaptive_tau(t, gm, w_rest, e2, ph, xc)
        out = None
        if log:
            out = _log_common(gm, e2[0], e2[1], {"saturated": float(sat)})
            out.update({f"Theta{i + 1}": xc[i] for i in range(4)})
            out.update({f"W{i + 1}": xc[4 + i] for i in range(20)})
        return tau1, tau2, rs1, rs2, dxc, out


class DscAdaptive(_DirectBase):
    """Section 6.3, Algorithm B; state ``[chi (2), Theta (4), W (20)]`` (or ``[chi]`` when
    ``known`` with the controller model ``params``: the law (6.22))."""

    def __init__(
        self,
        gains: TrackingGains,
        initial: DirectInitial | None = None,
        lam=(-1.0, 1.0),
        time_constants=(0.1, 0.1),
        known: MarineParams | None = None,
    ):
        super().__init__(gains, initial or sec63_initial(), lam)
        self.T = (float(time_constants[0]), float(time_constants[1]))
        self.known = known
        self.n_states = 2 if known is not None else 26
        if known is not None:
            self._th1 = theta1_star(known).tolist()
            self._th2 = theta2v_star(known).tolist()

    def initial_state(self) -> np.ndarray:
        chi0 = np.zeros(2)  # DECIDE-8: r0 S[...] = 0 with r(0) = 0
        if self.known is not None:
            return chi0
        return np.concatenate([chi0, self.init.theta0.ravel(), self.init.w0.ravel()])

    def control(self, t, x, xr, rs_d, xc, log=False):
        g = self.gains
        px, py, psi, u, v, r = x
        gm = geometry(px, py, psi, u, v, r, xr, rs_d, self.ref, g.a, g.g1, t)
        ed, cb, sb = gm.ed, gm.cb, gm.sb
        chi1, chi2 = xc[0], xc[1]
        # DSC virtual velocity (6.17): J_s^T x_r2 + B0 nu + chi = q2_true - r S[ed cb, ed sb] + chi
        q1 = gm.q1 - ed * sb * r + chi1
        q2 = gm.q2 + ed * cb * r + chi2
        e2 = (q1 - gm.q2d1, q2 - gm.q2d2)  # (6.20)
        dchi = ((r * ed * sb - chi1) / self.T[0], (-r * ed * cb - chi2) / self.T[1])  # (6.19)
        p21, p22 = phi2(gm, g.g1, gm.q1, gm.q2)  # along the true q2 (AMB-15)
        w_rest = (dchi[0] + p21 + gm.jg1 / g.g2 + e2[0], dchi[1] + p22 + gm.jg2 / g.g2 + e2[1])
        ph = phi1_list(u, v, r)
        if self.known is None:
            tau1, tau2, rs1, rs2, dxc, sat, _ = self._adaptive_tau(t, gm, w_rest, e2, ph, xc[2:])
            dxc = list(dchi) + dxc
        else:
            h = [sum(a * b for a, b in zip(row, ph, strict=False)) for row in self._th1]
            t21, t22, _ = self._th2
            # (6.22): tau = -(B0 Theta2*)^{-1}(F + w_rest + B0 Theta1* phi1), B0 = [-I2 0]
            a11, a22 = -1.0 / t21, -1.0 / t22
            tau_s = (
                -a11 * (gm.f1 + w_rest[0] - h[0]),
                -a22 * (gm.f2 + w_rest[1] - h[1]),
            )
            a_mat = np.diag([a11, a22]) if g.tau_max is not None else None
            tau1, tau2, rs1, rs2, _, _, sat = saturate(tau_s, a_mat, gm, self.ref, g.tau_max)
            dxc = list(dchi)
        out = None
        if log:
            out = _log_common(
                gm, e2[0], e2[1], {"saturated": float(sat), "chi1": chi1, "chi2": chi2}
            )
            if self.known is None:
                out.update({f"Theta{i + 1}": xc[2 + i] for i in range(4)})
                out.update({f"W{i + 1}": xc[6 + i] for i in range(20)})
        return tau1, tau2, rs1, rs2, dxc, out
