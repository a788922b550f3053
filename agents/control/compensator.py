"""Theorems 2.3.1 and 2.4.1: the adaptive dynamic compensator with amplitude/rate limits.

For plants of the class (2.1), ``dx = f(x) + B u`` with ``f`` and ``B`` unknown, the control
``u`` is the state of the compensator (2.29)-(2.30) and its rate is (2.41)

    du/dt = f_c = g + h Theta2 phi2 - 2 Theta3 P e - K_u e_u,

with the update laws (2.42)-(2.45), the augmented reference (2.31) and the closed-form
derivative (2.35)-(2.38) of ``u_d``.  Theorem 2.4.1 keeps ``|u_i| <= u_max`` and
``|du_i/dt| <= du_max`` by recomputing the reference input (2.67)-(2.74), see
:mod:`refswarm.agents.control.saturation`.  The algebra follows docs/ch02-saturation.md §3.3 step by step, with the
sign correction F4 (``H`` is ``f_c`` viewed as a function of ``r``), the dot restorations F1/F3
(``dx_r1`` in (2.38)) and the Lyapunov weight ½ on the Theta2 term (F5).

Variants (docs/ch02-saturation.md §3.7):

* ``"V0"`` Theorem 2.3.1, no limits (``u_max = du_max = inf`` is forced);
* ``"V1"`` Theorem 2.4.1;
* ``"V2"`` the saturation-unaware baseline of Fig. 2.7: the actuator state is limited but the
  reference input is not recomputed (``r = r_d``);
* ``"V3"`` Corollary 2.3.1 (derivative estimator (2.64)-(2.66) in place of the closed-form
  ``du_d/dt``; no Theta2, no Jacobian), combined with the Theorem 2.4.1 limits.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from refswarm.agents.control.compensator_kernel import compensator_rates, pack_constants
from refswarm.agents.control.derivative_estimator import DerivativeEstimatorGains, estimator_rates
from refswarm.agents.control.design import (
    DesignError,
    ReferenceModel,
    as_matrix,
    lqr_gain,
    require_positive_definite,
)
from refswarm.agents.control.saturation import clip_amplitude, sigma_star

VARIANTS = ("V0", "V1", "V2", "V3")


class ThetaRSingular(RuntimeError):
    """Theta_r became (numerically) singular, so H^{-1} of (2.69) does not exist (flag F21)."""


@dataclass(frozen=True)
class CompensatorDesign:
    """Known design data of Theorem 2.3.1.

    Parameters
    ----------
    reference : ReferenceModel
        ``A_r`` (Hurwitz), ``B_r``, ``T_r``.
    regressor : callable
        ``F(x) -> (s,)``, the known regressor of the matching condition (2.4).
    jacobian : callable
        ``F'(x) -> (s, n)``; not used by variant V3.
    s : int
        Dimension of ``F``.
    Lambda : array_like
        Known ``m x m`` matrix with ``B_s Lambda`` positive definite.
    R1, R2 : array_like
        LQR weights of (2.7).
    k_lambda : float
        Gain of the ``-1/2 k_lambda P e`` block of phi1 (2.10).
    Ku, Gamma1, Gamma_r, Gamma2, Gamma3 : array_like
        Compensator gain and learning rates (scalars mean multiples of the identity).
    """

    reference: ReferenceModel
    regressor: Callable[[np.ndarray], np.ndarray]
    jacobian: Callable[[np.ndarray], np.ndarray] | None
    s: int
    Lambda: np.ndarray | float = 1.0
    R1: np.ndarray | float = 1.0
    R2: np.ndarray | float = 1.0
    k_lambda: float = 1.0
    Ku: np.ndarray | float = 1.0
    Gamma1: np.ndarray | float = 1.0
    Gamma_r: np.ndarray | float = 1.0
    Gamma2: np.ndarray | float = 1.0
    Gamma3: np.ndarray | float = 1.0
    P: np.ndarray = field(init=False)
    K: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        n, m, s = self.reference.n, self.reference.m, int(self.s)
        if s < 1:
            raise DesignError(f"regressor dimension s must be >= 1, got {s}")
        fix = object.__setattr__
        fix(self, "Lambda", as_matrix(self.Lambda, m, m, "Lambda"))
        if abs(np.linalg.det(self.Lambda)) < 1e-12:
            raise DesignError("Lambda must be nonsingular")
        fix(self, "R1", as_matrix(self.R1, n, n, "R1"))
        fix(self, "R2", as_matrix(self.R2, m, m, "R2"))
        fix(self, "Ku", as_matrix(self.Ku, m, m, "K_u"))
        fix(self, "Gamma1", as_matrix(self.Gamma1, s + m + n, s + m + n, "Gamma1"))
        fix(self, "Gamma_r", as_matrix(self.Gamma_r, m, m, "Gamma_r"))
        fix(self, "Gamma2", as_matrix(self.Gamma2, s + m, s + m, "Gamma2"))
        fix(self, "Gamma3", as_matrix(self.Gamma3, n, n, "Gamma3"))
        for name, label in (
            ("R1", "R1"),
            ("R2", "R2"),
            ("Ku", "K_u"),
            ("Gamma1", "Gamma1"),
            ("Gamma_r", "Gamma_r"),
            ("Gamma2", "Gamma2"),
            ("Gamma3", "Gamma3"),
        ):
            require_positive_definite(getattr(self, name), label)
        if not self.k_lambda > 0:
            raise DesignError(f"k_lambda must be positive, got {self.k_lambda}")
        P, K = lqr_gain(self.reference.Ar, self.reference.Br, self.R1, self.R2)
        fix(self, "P", P)
        fix(self, "K", K)

    @property
    def n(self) -> int:
        return self.reference.n

    @property
    def m(self) -> int:
        return self.reference.m


@dataclass(frozen=True)
class CompensatorLimits:
    """Component-wise bounds ``|u_i| <= u_max`` and ``|du_i/dt| <= du_max`` (inf for none)."""

    u_max: float = np.inf
    du_max: float = np.inf

    def __post_init__(self) -> None:
        if not (self.u_max > 0 and self.du_max > 0):
            raise DesignError(f"limits must be positive, got {self.u_max}, {self.du_max}")


@dataclass(frozen=True)
class CompensatorInitial:
    """Initial reference, control and estimates (§3.1)."""

    xr1: np.ndarray
    xr2: np.ndarray
    u: np.ndarray
    Theta1: np.ndarray
    Theta_r: np.ndarray
    Theta2: np.ndarray | None = None
    Theta3: np.ndarray | None = None
    nu: np.ndarray | None = None  # V3 only; default u_d1 = Lambda Theta1 phi1 at e = 0


class AdaptiveCompensator:
    """The Theorem 2.3.1 / 2.4.1 controller as a small system with an explicit state vector.

    State layout (flat float64): ``[x_r1 (n), x_r2 (m), u (m), Theta1 (m*(s+m+n)),
    Theta_r (m*m), Theta2 (n*(s+m)), Theta3 (m*n)]``; variant V3 replaces Theta2 by
    ``[nu (m), k2 (m)]`` at the end.  Matrices are stored row-major.
    """

    def __init__(
        self,
        design: CompensatorDesign,
        initial: CompensatorInitial,
        limits: CompensatorLimits | None = None,
        variant: str = "V1",
        estimator: DerivativeEstimatorGains | None = None,
        singular_tol: float = 1e-6,
    ) -> None:
        if variant not in VARIANTS:
            raise DesignError(f"variant must be one of {VARIANTS}, got {variant!r}")
        if variant != "V3" and design.jacobian is None:
            raise DesignError(f"variant {variant} needs the regressor Jacobian F'(x)")
        self.design = design
        self.variant = variant
        self.limits = CompensatorLimits() if variant == "V0" else (limits or CompensatorLimits())
        self.estimator = estimator or DerivativeEstimatorGains()
        self.singular_tol = singular_tol
        n, m, s = design.n, design.m, design.s
        self.n, self.m, self.s = n, m, s
        q = s + m + n
        sizes = [("xr1", n), ("xr2", m), ("u", m), ("Theta1", m * q), ("Theta_r", m * m)]
        if variant == "V3":
            sizes += [("Theta3", m * n), ("nu", m), ("k2", m)]
        else:
            sizes += [("Theta2", n * (s + m)), ("Theta3", m * n)]
        self.slices: dict[str, slice] = {}
        start = 0
        for name, size in sizes:
            self.slices[name] = slice(start, start + size)
            start += size
        self.n_states = start
        self.shapes = {
            "Theta1": (m, q),
            "Theta_r": (m, m),
            "Theta2": (n, s + m),
            "Theta3": (m, n),
        }
        # constants of the right-hand side (§3.2)
        d = design
        self._Lam = d.Lambda
        self._P = d.P
        self._K = d.K
        self._N = np.vstack([d.K, -0.5 * d.k_lambda * d.P])
        self._Ar = d.reference.Ar
        self._Br = d.reference.Br
        self._ArBr = np.hstack([d.reference.Ar, d.reference.Br])
        self._JN = np.vstack([np.zeros((s, n)), self._N])  # [F'(x); N], F' filled per call
        self._Lam_is_identity = bool(np.array_equal(d.Lambda, np.eye(m)))
        self._Tr_inv = np.linalg.inv(d.reference.Tr)
        self._G1 = d.Gamma1
        self._Gr = d.Gamma_r
        self._G2 = d.Gamma2
        self._G3T = d.Gamma3.T
        self._Ku = d.Ku
        self._kl = d.k_lambda
        self._packed, self._dims = pack_constants(self) if variant != "V3" else (None, None)
        self._x0 = self._initial_state(initial)

    # ----------------------------------------------------------------- state handling
    def _initial_state(self, ini: CompensatorInitial) -> np.ndarray:
        n, m = self.n, self.m
        z = np.zeros(self.n_states)
        z[self.slices["xr1"]] = as_matrix(ini.xr1, n, 1, "x_r1(0)").ravel()
        z[self.slices["xr2"]] = as_matrix(ini.xr2, m, 1, "x_r2(0)").ravel()
        u0 = as_matrix(ini.u, m, 1, "u(0)").ravel()
        if np.any(np.abs(u0) > self.limits.u_max):
            raise DesignError(f"|u(0)| must not exceed u_max = {self.limits.u_max} (flag F20)")
        z[self.slices["u"]] = u0
        for name in ("Theta1", "Theta_r", "Theta3") + (("Theta2",) if self.variant != "V3" else ()):
            value = getattr(ini, name)
            rows, cols = self.shapes[name]
            if value is None:
                value = np.zeros((rows, cols))
            z[self.slices[name]] = as_matrix(value, rows, cols, f"{name}(0)").ravel()
        if self.variant == "V3":
            z[self.slices["k2"]] = self.estimator.k2_0
            z[self.slices["nu"]] = (
                self._ud1(z, None) if ini.nu is None else as_matrix(ini.nu, m, 1, "nu(0)").ravel()
            )
        self._check_theta_r(z[self.slices["Theta_r"]].reshape(m, m))
        return z

    def initial_state(self) -> np.ndarray:
        """A fresh copy of the initial controller state."""
        return self._x0.copy()

    def unpack(self, xc: np.ndarray) -> dict[str, np.ndarray]:
        """Named views of the state (matrices reshaped)."""
        out = {}
        for name, sl in self.slices.items():
            v = xc[..., sl]
            if name in self.shapes:
                v = v.reshape(v.shape[:-1] + self.shapes[name])
            out[name] = v
        return out

    def output(self, xc: np.ndarray) -> np.ndarray:
        """The control ``u`` (2.30): a state of the compensator."""
        return xc[self.slices["u"]]

    def _ud1(self, xc: np.ndarray, x: np.ndarray | None) -> np.ndarray:
        """``Lambda Theta1 phi1`` (V3 initialisation: nu(0) = u_d1(0) with e(0) from x_r1)."""
        Theta1 = xc[self.slices["Theta1"]].reshape(self.shapes["Theta1"])
        xr1 = xc[self.slices["xr1"]]
        x = xr1 if x is None else x
        e = x - xr1
        phi1 = np.concatenate(
            [self.design.regressor(x), self._K @ e, -0.5 * self._kl * self._P @ e]
        )
        return self._Lam @ (Theta1 @ phi1)

    def _check_theta_r(self, Theta_r: np.ndarray) -> None:
        if self.m == 1:
            ok = abs(Theta_r[0, 0]) > 1e-300
        else:
            sv = np.linalg.svd(Theta_r, compute_uv=False)
            ok = sv[-1] >= self.singular_tol * sv[0]
        if not ok or not np.all(np.isfinite(Theta_r)):
            raise ThetaRSingular(f"Theta_r is singular: {Theta_r.tolist()}")

    # ----------------------------------------------------------------- right-hand side
    def evaluate(self, t: float, xc: np.ndarray, x: np.ndarray, r_d: np.ndarray):
        """All of §3.3 at one point: returns ``(dxc, outputs)``.

        ``outputs`` holds the algebraic signals e, e_u, u_d, r, du_star (candidate rate),
        du (applied rate), sigma (limiting factors).  Variants V0-V2 run the compiled kernel
        :func:`refswarm.agents.control.compensator_kernel.compensator_rates`; V3 (the
        derivative estimator in place of the closed form) is evaluated here.
        """
        if self.variant == "V3":
            return self._evaluate_v3(xc, x, r_d)
        n, m = self.n, self.m
        x = np.ascontiguousarray(x, dtype=float)
        F = np.ascontiguousarray(self.design.regressor(x), dtype=float)
        J = np.ascontiguousarray(self.design.jacobian(x), dtype=float).reshape(self.s, n)
        dxc = np.empty(self.n_states)
        out = np.empty(n + 6 * m)
        lim = self.limits
        compensator_rates(
            np.ascontiguousarray(xc, dtype=float), x, F, J,
            np.ascontiguousarray(r_d, dtype=float).reshape(m), self._packed, self._dims,
            float(lim.u_max), float(lim.du_max), dxc, out,
        )  # fmt: skip
        o = out[n:].reshape(6, m)
        outputs = {
            "e": out[:n], "e_u": o[0], "u_d": o[1], "r": o[2], "du_star": o[3], "du": o[4],
            "sigma": o[5],
        }  # fmt: skip
        return dxc, outputs

    def _evaluate_v3(self, xc: np.ndarray, x: np.ndarray, r_d: np.ndarray):
        """Corollary 2.3.1 (V3): (2.52)-(2.53) with the derivative estimator (2.64)-(2.66)."""
        n, m, s = self.n, self.m, self.s
        sl = self.slices
        Lam = self._Lam
        xr2 = xc[sl["xr2"]]
        u = xc[sl["u"]]
        Theta1 = xc[sl["Theta1"]].reshape(m, s + m + n)
        Theta_r = xc[sl["Theta_r"]].reshape(m, m)
        Theta3 = xc[sl["Theta3"]].reshape(m, n)
        e = x - xc[sl["xr1"]]
        p = self._P @ e
        p2 = p[n - m :]
        F = self.design.regressor(x)
        phi1 = np.concatenate([F, self._N @ e])
        G1phi1 = self._G1 @ phi1
        Grxr2 = self._Gr @ xr2
        a_r = xr2 @ Grxr2
        dxr1 = self._ArBr @ xc[: n + m]
        Tinv_xr2 = self._Tr_inv @ xr2
        dxc = np.empty_like(xc)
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
        M = Lam @ Theta_r @ self._Tr_inv
        w = c + M @ r_d
        lim = self.limits
        sig = sigma_star(u, w, lim.u_max, lim.du_max)
        du = sig * w
        if np.all(sig == 1.0):
            r = r_d
        else:
            r = r_d + ((du - w) / M[0, 0] if m == 1 else np.linalg.solve(M, du - w))
        dxc[sl["xr1"]] = dxr1
        dxc[sl["xr2"]] = self._Tr_inv @ (r - xr2)
        dxc[sl["u"]] = du
        dxc[sl["Theta1"]] = ((-p2)[:, None] * G1phi1).ravel()
        dxc[sl["Theta_r"]] = ((-p2)[:, None] * Grxr2).ravel()
        dxc[sl["Theta3"]] = (eu[:, None] * (self._G3T @ p)).ravel()
        outputs = {"e": e, "e_u": eu, "u_d": ud, "r": r, "du_star": w, "du": du, "sigma": sig}
        return dxc, outputs

    def derivative(self, t: float, xc: np.ndarray, x: np.ndarray, r_d: np.ndarray) -> np.ndarray:
        """``dxc/dt`` for plant state ``x`` and desired reference input ``r_d``."""
        return self.evaluate(t, xc, x, r_d)[0]

    def post_step(self, xc: np.ndarray) -> np.ndarray:
        """Project ``u`` onto its amplitude bound and check Theta_r (§3.4-§3.5)."""
        sl = self.slices["u"]
        xc[sl] = clip_amplitude(xc[sl], self.limits.u_max)
        self._check_theta_r(xc[self.slices["Theta_r"]].reshape(self.m, self.m))
        return xc


@dataclass(frozen=True)
class TrueParameters:
    """The unknown ideal parameters of (2.4)-(2.5) and Theorem 2.3.1 (for diagnostics only)."""

    Theta1: np.ndarray
    Theta_r: np.ndarray
    Theta2: np.ndarray
    Theta3: np.ndarray
    BsLambda: np.ndarray


def lyapunov(
    ctrl: AdaptiveCompensator,
    xc: np.ndarray,
    x: np.ndarray,
    true: TrueParameters,
    theta2_weight: float = 0.5,
) -> float:
    """The Lyapunov function (2.50) with the corrected weight ½ on the Theta2 term (flag F5).

    ``V = e'Pe + ½ e_u'e_u + tr[BsΛ Θ̃1 Γ1⁻¹ Θ̃1'] + ½ tr[Θ̃2 Γ2⁻¹ Θ̃2'] + tr[Θ̃3 Γ3⁻¹ Θ̃3']
    + tr[BsΛ Θ̃r Γr⁻¹ Θ̃r']``.  Theorem 2.3.1 variants only (V0-V2).  ``theta2_weight = 1`` gives
    the printed (2.50), which is not a Lyapunov function of the printed law (2.44).
    """
    d = ctrl.design
    z = ctrl.unpack(xc)
    e = x - z["xr1"]
    _, out = ctrl.evaluate(0.0, xc, x, np.zeros(ctrl.m))
    eu = out["e_u"]
    dT1 = z["Theta1"] - true.Theta1
    dTr = z["Theta_r"] - true.Theta_r
    dT2 = z["Theta2"] - true.Theta2
    dT3 = z["Theta3"] - true.Theta3
    W = true.BsLambda
    return float(
        e @ d.P @ e
        + 0.5 * eu @ eu
        + np.trace(W @ dT1 @ np.linalg.solve(d.Gamma1, dT1.T))
        + theta2_weight * np.trace(dT2 @ np.linalg.solve(d.Gamma2, dT2.T))
        + np.trace(dT3 @ np.linalg.solve(d.Gamma3, dT3.T))
        + np.trace(W @ dTr @ np.linalg.solve(d.Gamma_r, dTr.T))
    )


__all__ = [
    "AdaptiveCompensator",
    "CompensatorDesign",
    "CompensatorInitial",
    "CompensatorLimits",
    "ThetaRSingular",
    "TrueParameters",
    "VARIANTS",
    "lyapunov",
    "require_positive_definite",
]
