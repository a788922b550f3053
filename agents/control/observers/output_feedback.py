"""Observer-based output feedback of Chapter 8: observer (Theorem 8.3.1) + backstepping (8.4.1).

Plant class (8.1)-(8.4): ``dx1 = f1 + g1 u1``, ``dx2 = f2 + g2 u2``, ``y = x1``, with the first
``q`` outputs of relative degree one (``g1 = Lambda_q^T g1s``).  The observer knows ``f1``, ``g1s``
and their Jacobians at ``(y, xhat2, t)`` (A-1) and a constant ``B`` (p x (m - q)) with
``Lambdabar_q W2s B`` nonsingular (assumption 3, A-2).

States: ``xhat1, xhat2a, omega, Omega, xhat_u1, xhat_u2, dxhat_u2`` (m each) and the AIVSDE
(4m) fed with ``r = y - xhat_u1 - xhat_u2 + Omega`` (spec 1.4.8).  Per right-hand side the
evaluation order of spec 3.3 is followed (no algebraic loop: ``dz`` comes from estimator states).

Corrections used (spec register): A-2 (Lambdabar), A-15 (dz), A-22 (alpha1 dxhat_u1 in gamma),
A-23 (dyd, ddyd), A-39 (D = P1o^-1 K).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from refswarm.agents.control.observers.aivsde import Aivsde, AivsdeGains
from refswarm.agents.control.observers.prediction_observer import (
    MeasuredModel,
    ObserverDesign,
    _square,
)
from refswarm.agents.control.observers.riccati import lyapunov

Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class ControlledModel:
    """``MeasuredModel`` plus the input structure: ``q``, ``g1s(y, xhat2, t)`` (q x q), ``B``."""

    base: MeasuredModel
    q: int
    B: np.ndarray
    g1s: Callable[[np.ndarray, np.ndarray, float], np.ndarray] | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.q <= self.base.m:
            raise ValueError("need 0 <= q <= m")
        if self.q > 0 and self.g1s is None:
            raise ValueError("q > 0 needs g1s")
        object.__setattr__(self, "B", np.atleast_2d(np.asarray(self.B, dtype=float)))


@dataclass(frozen=True)
class TrackingDesign:
    """``A1t`` (m x m), ``A2t`` ((m-q) x (m-q)) Hurwitz; ``P1t``, ``P2t`` from (8.33) unless given."""

    A1t: np.ndarray
    A2t: np.ndarray
    Q1t: np.ndarray | None = None
    Q2t: np.ndarray | None = None
    P1t: np.ndarray | None = None
    P2t: np.ndarray | None = None
    lambda_Nt: float = field(init=False)

    def __post_init__(self) -> None:
        A1t = np.atleast_2d(np.asarray(self.A1t, dtype=float))
        A2t = np.atleast_2d(np.asarray(self.A2t, dtype=float))
        object.__setattr__(self, "A1t", A1t)
        object.__setattr__(self, "A2t", A2t)
        for a, qn, pn in ((A1t, "Q1t", "P1t"), (A2t, "Q2t", "P2t")):
            n = a.shape[0]
            Q = getattr(self, qn)
            P = getattr(self, pn)
            if P is None:
                if Q is None:
                    raise ValueError(f"give {qn} or {pn}")
                P = lyapunov(a, _square(Q, n))
            else:
                P = _square(P, n)
                if Q is None:  # the implied Q
                    Q = -(a.T @ P + P @ a)
            object.__setattr__(self, qn, _square(Q, n))
            object.__setattr__(self, pn, P)
        lam = max(
            np.max(np.real(np.linalg.eigvals(np.linalg.solve(self.Q1t, self.P1t)))),
            np.max(np.real(np.linalg.eigvals(np.linalg.solve(self.Q2t, self.P2t)))),
        )
        object.__setattr__(self, "lambda_Nt", float(lam))


class ObserverBasedController:
    """Theorems 8.3.1 + 8.4.1; ``evaluate(t, s, y) -> (ds, u, signals)``.

    ``law2(t, sig) -> u2`` replaces the Theorem 8.4.1 ``u2`` (used by Example 8.5.3, whose input
    is not square).  ``u_max`` clips every input component; the clipped input drives the plant,
    the observer and the ``xhat_u`` filters alike (D-6).
    """

    def __init__(
        self,
        model: ControlledModel,
        design: ObserverDesign,
        tracking: TrackingDesign | None,
        est: AivsdeGains,
        y_d: Reference,
        alphas: tuple[float, float, float] = (1.0, 1.0, 1.0),
        u_max: float | None = None,
        law2: Callable[[float, dict], np.ndarray] | None = None,
    ) -> None:
        self.mod = model
        base = model.base
        self.m, self.p, self.q = base.m, base.p, model.q
        self.d = design
        self.tr = tracking
        self.est = Aivsde(est, self.m)
        self.y_d = y_d
        self.alphas = alphas
        self.u_max = u_max
        self.law2 = law2
        self.n_u2 = model.B.shape[1]
        self.size = 7 * self.m + self.est.size
        m, q = self.m, self.q
        self.Lq = np.eye(m)[:q]
        self.Lbq = np.eye(m)[q:]
        self._P2inv_P1 = np.linalg.solve(design.P2, design.P1)
        self._A1D = design.A1 + design.D
        if tracking is not None and law2 is None:
            self._P2tinv_P1t = np.linalg.solve(tracking.P2t, self.Lbq @ tracking.P1t)

    def initial_state(self, y0, xhat1_0, xhat2_0, z0=None) -> np.ndarray:
        m, p = self.m, self.p
        s = np.zeros(self.size)
        s[:m] = xhat1_0
        s[m : m + p] = xhat2_0
        s[7 * m :] = self.est.initial_state(np.asarray(y0, dtype=float), z0)
        return s

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return u if self.u_max is None else np.clip(u, -self.u_max, self.u_max)

    def evaluate(self, t: float, s: np.ndarray, y: np.ndarray):
        m, p, q, d, base = self.m, self.p, self.q, self.d, self.mod.base
        a1, a2, a3 = self.alphas
        xhat1, xhat2 = s[:m], s[m : m + p]
        omega, Omega = s[2 * m : 3 * m], s[3 * m : 4 * m]
        xu1, xu2, dxu2 = s[4 * m : 5 * m], s[5 * m : 6 * m], s[6 * m : 7 * m]
        ds_est, z, dz = self.est.evaluate(s[7 * m :], y - xu1 - xu2 + Omega)  # 1
        e1o = y - xhat1  # 2
        f1 = base.f1(y, xhat2, t)
        e2o = f1 + omega - dxu2 + a1 * xu1 + d.A1 @ e1o - z
        yd, dyd, ddyd = self.y_d(t)
        W1 = base.W1(y, xhat2, t)
        W2s = base.W2s(y, xhat2, t)
        Wa = base.Wa(y, xhat2, t)
        W3 = base.W3(y, xhat2, t)
        W2 = np.hstack([W2s, Wa])
        tr = self.tr
        De1o = d.D @ e1o
        if q > 0:  # 3-4
            e1t = yd - xhat1
            g1s = self.mod.g1s(y, xhat2, t)
            u1 = self._clip(np.linalg.solve(g1s, self.Lq @ (dyd - f1 + De1o - tr.A1t @ e1t)))
            g1u1 = self.Lq.T @ (g1s @ u1)
        else:
            u1 = np.zeros(0)
            g1u1 = np.zeros(m)
        dxu1 = g1u1 - a1 * xu1  # 5 (8.7)
        dxu = dxu1 + dxu2  # 6
        gamma = (  # 7 (8.30)
            self._P2inv_P1 @ e1o
            - d.A1 @ (self._A1D @ e1o - e2o)
            + dz
            + d.A2 @ e2o
            - W3
            - W1 @ (z + dxu - omega + 0.5 * (W1.T @ (d.P2 @ e2o)))
            - a1 * dxu1
            - a2 * dxu2
            - a3 * xu2
        )
        W2inv_gamma = np.linalg.solve(W2, gamma)
        sig = {
            "y": y, "xhat1": xhat1, "xhat2": xhat2, "z": z, "dz": dz, "e1o": e1o, "e2o": e2o,
            "omega": omega, "dxu": dxu, "gamma": gamma, "W1": W1, "W2s": W2s, "W2": W2,
            "W2inv_gamma": W2inv_gamma, "yd": yd, "dyd": dyd, "ddyd": ddyd, "f1": f1,
        }  # fmt: skip
        if self.n_u2 == 0:
            u2 = np.zeros(0)
        elif self.law2 is not None:
            u2 = self._clip(np.asarray(self.law2(t, sig), dtype=float))
        else:
            e1t = yd - xhat1
            Lb = self.Lbq
            e2t = Lb @ f1 - Lb @ (dyd + De1o - tr.A1t @ e1t)  # 8
            WD = W1 - d.D
            inner = (
                -W1 @ (z - omega + dxu)
                + ddyd
                - W2s @ W2inv_gamma[:p]
                - W3
                + d.D @ (self._A1D @ e1o - e2o)
                - tr.A1t @ (tr.A1t @ e1t - Lb.T @ e2t)
            )
            br = (
                Lb @ inner
                + self._P2tinv_P1t @ e1t
                + tr.A2t @ e2t
                - 0.5 * Lb @ WD @ WD.T @ Lb.T @ (tr.P2t @ e2t)
            )
            u2 = self._clip(np.linalg.solve(Lb @ W2s @ self.mod.B, br))  # 9 (8.32)
            sig["e1t"], sig["e2t"] = e1t, e2t
        W2sBu2 = W2s @ (self.mod.B @ u2) if self.n_u2 else np.zeros(m)
        dxhat1 = f1 + g1u1 - De1o
        dx2a = W2inv_gamma + np.linalg.solve(W2, W2sBu2)
        ddxu2 = W2sBu2 - a2 * dxu2 - a3 * xu2
        ds = np.concatenate([dxhat1, dx2a, Wa @ dx2a[p:], omega, dxu1, dxu2, ddxu2, ds_est])
        u = np.concatenate([u1, u2])
        sig["Vo"] = float(e1o @ d.P1 @ e1o + e2o @ d.P2 @ e2o)
        return ds, u, sig
