"""The numpy form of ``AdaptiveCompensator.evaluate`` (docs/ch02-saturation.md §3.3), kept as the
test oracle of the compiled kernel :mod:`refswarm.agents.control.compensator_kernel` only.

``evaluate(ctrl, t, xc, x, r_d)`` is the method body that the kernel replaced, unchanged.
"""

from __future__ import annotations

import numpy as np

from refswarm.agents.control.derivative_estimator import estimator_rates
from refswarm.agents.control.saturation import sigma_star


def evaluate(self, t: float, xc: np.ndarray, x: np.ndarray, r_d: np.ndarray):
    """All of §3.3 at one point: returns ``(dxc, outputs)``.

    ``outputs`` holds the algebraic signals e, e_u, u_d, r, du_star (candidate rate),
    du (applied rate), sigma (limiting factors).
    """
    n, m, s = self.n, self.m, self.s
    sl = self.slices
    Lam = None if self._Lam_is_identity else self._Lam
    xr2 = xc[sl["xr2"]]
    u = xc[sl["u"]]
    Theta1 = xc[sl["Theta1"]].reshape(m, s + m + n)
    Theta_r = xc[sl["Theta_r"]].reshape(m, m)
    Theta3 = xc[sl["Theta3"]].reshape(m, n)
    # 1-3: errors and regressors; phi1 = [F; K e; -1/2 k_lambda P e] (2.10)
    e = x - xc[sl["xr1"]]
    p = self._P @ e
    p2 = p[n - m :]
    F = self.design.regressor(x)
    phi1 = np.concatenate([F, self._N @ e])
    G1phi1 = self._G1 @ phi1
    Grxr2 = self._Gr @ xr2
    a_r = xr2 @ Grxr2
    dxr1 = self._ArBr @ xc[: n + m]  # A_r x_r1 + B_r x_r2, x_r1 and x_r2 are adjacent
    Tinv_xr2 = self._Tr_inv @ xr2
    dxc = np.empty_like(xc)
    if self.variant != "V3":
        Theta2 = xc[sl["Theta2"]].reshape(n, s + m)
        JN = self._JN
        JN[:s] = self.design.jacobian(x)
        Theta12 = Theta1[:, s:]
        # 4-6
        ud = Theta1 @ phi1 + Theta_r @ xr2
        h = Theta1 @ JN  # Lambda (Theta11 F' + Theta12 N) of (2.37)
        inner = -(phi1 @ G1phi1 + a_r) * p2 - Theta12 @ (self._N @ dxr1) - Theta_r @ Tinv_xr2
        if Lam is not None:
            ud = Lam @ ud
            h = Lam @ h
            inner = Lam @ inner
        eu = u - ud
        phi2 = np.concatenate([F, u])
        # 9: the r-independent part of f_c (2.67)-(2.68), sign-corrected (F4)
        c = inner + h @ (self._Ar @ x + Theta2 @ phi2) - 2.0 * (Theta3 @ p) - self._Ku @ eu
        dxc[sl["Theta2"]] = ((-(h.T @ eu))[:, None] * (self._G2 @ phi2)).ravel()
    else:
        Lam = self._Lam
        nu = xc[sl["nu"]]
        k2 = xc[sl["k2"]]
        ud1 = Lam @ (Theta1 @ phi1)
        dnu, dk2 = estimator_rates(ud1 - nu, k2, self.estimator)
        ud = nu + Lam @ (Theta_r @ xr2)
        eu = u - ud
        # (2.52)-(2.53) with the dot of F31 restored
        c = dnu + Lam @ (-a_r * p2 - Theta_r @ Tinv_xr2) - 2.0 * (Theta3 @ p) - self._Ku @ eu
        dxc[sl["nu"]] = dnu
        dxc[sl["k2"]] = dk2
    # 10-13: H(S, r) = c + M r, limit, and the exact inverse (2.73)
    M = Theta_r @ self._Tr_inv if Lam is None else Lam @ Theta_r @ self._Tr_inv
    w = c + M @ r_d
    lim = self.limits
    if self.variant == "V0":
        sig = np.ones(m)
        du = w
        r = r_d
    else:
        sig = sigma_star(u, w, lim.u_max, lim.du_max)
        du = sig * w
        if self.variant == "V2" or np.all(sig == 1.0):
            r = r_d
        else:
            r = r_d + ((du - w) / M[0, 0] if m == 1 else np.linalg.solve(M, du - w))
    dxc[sl["xr1"]] = dxr1
    dxc[sl["xr2"]] = self._Tr_inv @ (r - xr2)
    dxc[sl["u"]] = du
    # 16: adaptation (2.42), (2.43), (2.45)
    dxc[sl["Theta1"]] = ((-p2)[:, None] * G1phi1).ravel()
    dxc[sl["Theta_r"]] = ((-p2)[:, None] * Grxr2).ravel()
    dxc[sl["Theta3"]] = (eu[:, None] * (self._G3T @ p)).ravel()
    outputs = {"e": e, "e_u": eu, "u_d": ud, "r": r, "du_star": w, "du": du, "sigma": sig}
    return dxc, outputs
