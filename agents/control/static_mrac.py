"""Theorem 2.2.2: adaptive static control law for the plant class (2.1), no actuator limits.

``u = Lambda (Theta1 phi1 + Theta_r r)`` (2.16) with the reference (2.2),
``dx_r1 = A_r x_r1 + B_r r``, and the update laws (2.17)-(2.18)
``dTheta1 = -P2' e phi1' Gamma1``, ``dTheta_r = -P2' e r' Gamma_r``.  It is the baseline the
dynamic compensator of Theorem 2.3.1 extends; it does not handle saturation.
"""

from __future__ import annotations

import numpy as np

from refswarm.agents.control.compensator import (
    CompensatorDesign,
    CompensatorInitial,
    TrueParameters,
)
from refswarm.agents.control.design import as_matrix


class StaticAdaptiveLaw:
    """Theorem 2.2.2 as a system with state ``[x_r1 (n), Theta1 (m*(s+m+n)), Theta_r (m*m)]``.

    Only the reference model, regressor, Lambda, R1, R2, k_lambda, Gamma1 and Gamma_r of the
    design are used.
    """

    def __init__(self, design: CompensatorDesign, initial: CompensatorInitial) -> None:
        self.design = design
        n, m, s = design.n, design.m, design.s
        self.n, self.m, self.s = n, m, s
        q = s + m + n
        self.slices = {
            "xr1": slice(0, n),
            "Theta1": slice(n, n + m * q),
            "Theta_r": slice(n + m * q, n + m * q + m * m),
        }
        self.shapes = {"Theta1": (m, q), "Theta_r": (m, m)}
        self.n_states = n + m * q + m * m
        self._N = np.vstack([design.K, -0.5 * design.k_lambda * design.P])
        x0 = np.zeros(self.n_states)
        x0[self.slices["xr1"]] = as_matrix(initial.xr1, n, 1, "x_r1(0)").ravel()
        x0[self.slices["Theta1"]] = as_matrix(initial.Theta1, m, q, "Theta1(0)").ravel()
        x0[self.slices["Theta_r"]] = as_matrix(initial.Theta_r, m, m, "Theta_r(0)").ravel()
        self._x0 = x0

    def initial_state(self) -> np.ndarray:
        return self._x0.copy()

    def unpack(self, xc: np.ndarray) -> dict[str, np.ndarray]:
        return {
            name: xc[sl].reshape(self.shapes[name]) if name in self.shapes else xc[sl]
            for name, sl in self.slices.items()
        }

    def evaluate(self, t: float, xc: np.ndarray, x: np.ndarray, r: np.ndarray):
        """``(dxc, outputs)``; ``outputs["u"]`` is the control (2.16)."""
        d = self.design
        n, m, s = self.n, self.m, self.s
        xr1 = xc[self.slices["xr1"]]
        Theta1 = xc[self.slices["Theta1"]].reshape(m, s + m + n)
        Theta_r = xc[self.slices["Theta_r"]].reshape(m, m)
        e = x - xr1
        p2 = (d.P @ e)[n - m :]
        phi1 = np.concatenate([d.regressor(x), self._N @ e])
        u = d.Lambda @ (Theta1 @ phi1 + Theta_r @ r)
        dxc = np.empty_like(xc)
        dxc[self.slices["xr1"]] = d.reference.Ar @ xr1 + d.reference.Br @ r
        dxc[self.slices["Theta1"]] = (-p2[:, None] * (d.Gamma1 @ phi1)).ravel()
        dxc[self.slices["Theta_r"]] = (-p2[:, None] * (d.Gamma_r @ r)).ravel()
        return dxc, {"e": e, "u": u, "r": r}

    def derivative(self, t: float, xc: np.ndarray, x: np.ndarray, r: np.ndarray) -> np.ndarray:
        return self.evaluate(t, xc, x, r)[0]

    def output(self, xc: np.ndarray) -> None:
        return None  # u depends on x and r: read outputs["u"] of evaluate

    def post_step(self, xc: np.ndarray) -> np.ndarray:
        return xc

    def lyapunov(self, xc: np.ndarray, x: np.ndarray, true: TrueParameters) -> float:
        """(2.20): ``e'Pe + tr[BsΛ Θ̃1 Γ1⁻¹ Θ̃1'] + tr[BsΛ Θ̃r Γr⁻¹ Θ̃r']``."""
        d = self.design
        z = self.unpack(xc)
        e = x - z["xr1"]
        dT1 = z["Theta1"] - true.Theta1
        dTr = z["Theta_r"] - true.Theta_r
        W = true.BsLambda
        return float(
            e @ d.P @ e
            + np.trace(W @ dT1 @ np.linalg.solve(d.Gamma1, dT1.T))
            + np.trace(W @ dTr @ np.linalg.solve(d.Gamma_r, dTr.T))
        )
