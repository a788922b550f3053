"""Predictor-based output feedback of Chapter 9: Theorem 9.3.1 / Corollary 9.3.1 (predictor) and
Theorem 9.4.1 / Corollary 9.4.1 (controller), for largely unknown ``f`` and ``g``.

The predictor uses designer-chosen ``phi1(y, v, t)`` with ``W2 = dphi1/dv`` nonsingular,
``gamma1 = Lambda_q^T gamma1s(y, v, t)`` (A-30) and ``gamma2(y, v, t)`` (m x (m - q), A-31):

- (9.9)  ``dxhat1 = phi1 + gamma1 u1``;  (9.10) ``dv = phi2 + gamma2 u2``;
- (9.7)  ``dxhat_u1 = gamma1 u1 - alpha1 xhat_u1``;  (9.8) ``ddxhat_u2 = W2 gamma2 u2 - ...``;
- AIVSDE fed with ``r = y - xhat_u1 - xhat_u2`` (no omega in Chapter 9).

:func:`corollary_predictor` builds the Corollary 9.3.1 choice ``phi1 = v``, ``W2 = I``, constant
``gamma1 = B1``, ``gamma2 = B2``.  Corrections: A-15, A-23, A-33 (divide by B), A-34, A-35, A-36.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from refswarm.agents.control.observers.aivsde import Aivsde, AivsdeGains
from refswarm.agents.control.observers.output_feedback import Reference, TrackingDesign
from refswarm.agents.control.observers.prediction_observer import _square
from refswarm.agents.control.observers.riccati import bound_lambda, riccati_like

Fn = Callable[[np.ndarray, np.ndarray, float], np.ndarray]


@dataclass(frozen=True)
class PredictorModel:
    """Designer functions of Theorem 9.3.1, each of ``(y, v, t)``."""

    m: int
    q: int
    phi1: Fn
    W1: Fn
    W2: Fn
    gamma2: Fn
    gamma1s: Fn | None = None
    W3: Fn | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.q <= self.m:
            raise ValueError("need 0 <= q <= m")
        if self.q > 0 and self.gamma1s is None:
            raise ValueError("q > 0 needs gamma1s")
        if self.W3 is None:
            m = self.m
            object.__setattr__(self, "W3", lambda y, v, t: np.zeros(m))


def corollary_predictor(m: int, q: int, B1s=None, B2=None, B2_of_y: Fn | None = None):
    """Corollary 9.3.1: ``phi1 = v``, ``W1 = W3 = 0``, ``W2 = I``, ``gamma1 = [B1s; 0]``, ``gamma2 = B2``.

    ``B2_of_y(y, v, t)`` allows the output-dependent ``B(y)`` of Example 9.5.3.
    """
    eye, zero = np.eye(m), np.zeros((m, m))
    if B2_of_y is None:
        B2c = np.atleast_2d(np.asarray(B2, dtype=float)).reshape(m, m - q)
        B2_of_y = lambda y, v, t: B2c  # noqa: E731
    g1s = None
    if q > 0:
        B1c = np.atleast_2d(np.asarray(B1s, dtype=float))
        g1s = lambda y, v, t: B1c  # noqa: E731
    return PredictorModel(
        m=m,
        q=q,
        phi1=lambda y, v, t: v,
        W1=lambda y, v, t: zero,
        W2=lambda y, v, t: eye,
        gamma2=B2_of_y,
        gamma1s=g1s,
    )


@dataclass(frozen=True)
class PredictorDesign:
    """``A1o, A2o`` Hurwitz, ``Q1o, Q2o > 0``; ``P1o, P2o`` from (9.14)-(9.15) (no K in Ch. 9)."""

    A1: np.ndarray
    A2: np.ndarray
    Q1: np.ndarray
    Q2: np.ndarray
    root: str = "min"
    P1: np.ndarray = field(init=False)
    P2: np.ndarray = field(init=False)
    lambda_No: float = field(init=False)

    def __post_init__(self) -> None:
        m = np.atleast_2d(self.A1).shape[0]
        for k in ("A1", "A2", "Q1", "Q2"):
            object.__setattr__(self, k, _square(getattr(self, k), m))
        P1 = riccati_like(self.A1, np.eye(m), self.Q1).pick(self.root)
        P2 = riccati_like(self.A2, self.A1, self.Q2).pick(self.root)
        object.__setattr__(self, "P1", P1)
        object.__setattr__(self, "P2", P2)
        object.__setattr__(self, "lambda_No", bound_lambda(P1, self.Q1, P2, self.Q2))


class PredictorController:
    """Theorem 9.3.1 + 9.4.1 (Corollaries when built by :func:`corollary_predictor`).

    ``evaluate(t, s, y) -> (ds, u, signals)``; states ``xhat1, v, xhat_u1, xhat_u2, dxhat_u2``
    (m each) and the AIVSDE (4m).
    """

    def __init__(
        self,
        model: PredictorModel,
        design: PredictorDesign,
        tracking: TrackingDesign,
        est: AivsdeGains,
        y_d: Reference,
        alphas: tuple[float, float, float] = (1.0, 1.0, 1.0),
        u_max: float | None = None,
    ) -> None:
        self.mod, self.d, self.tr = model, design, tracking
        self.m, self.q = model.m, model.q
        self.est = Aivsde(est, self.m)
        self.y_d, self.alphas, self.u_max = y_d, alphas, u_max
        self.size = 5 * self.m + self.est.size
        m, q = self.m, self.q
        self.Lq, self.Lbq = np.eye(m)[:q], np.eye(m)[q:]
        self._P2inv_P1 = np.linalg.solve(design.P2, design.P1)
        self._P2tinv_P1t = np.linalg.solve(tracking.P2t, self.Lbq @ tracking.P1t)

    def initial_state(self, y0, xhat1_0, v0, z0=None) -> np.ndarray:
        m = self.m
        s = np.zeros(self.size)
        s[:m] = xhat1_0
        s[m : 2 * m] = v0
        s[5 * m :] = self.est.initial_state(np.asarray(y0, dtype=float), z0)
        return s

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return u if self.u_max is None else np.clip(u, -self.u_max, self.u_max)

    def evaluate(self, t: float, s: np.ndarray, y: np.ndarray):
        m, q, d, tr, mod = self.m, self.q, self.d, self.tr, self.mod
        a1, a2, a3 = self.alphas
        xhat1, v = s[:m], s[m : 2 * m]
        xu1, xu2, dxu2 = s[2 * m : 3 * m], s[3 * m : 4 * m], s[4 * m : 5 * m]
        ds_est, z, dz = self.est.evaluate(s[5 * m :], y - xu1 - xu2)
        phi1 = mod.phi1(y, v, t)
        W1, W2, W3 = mod.W1(y, v, t), mod.W2(y, v, t), mod.W3(y, v, t)
        g2 = mod.gamma2(y, v, t)
        e1o = y - xhat1
        e2o = phi1 - dxu2 + a1 * xu1 + d.A1 @ e1o - z  # (9.12)-(9.13), A-36
        yd, dyd, ddyd = self.y_d(t)
        e1t = yd - xhat1
        if q > 0:
            g1s = mod.gamma1s(y, v, t)
            u1 = self._clip(np.linalg.solve(g1s, self.Lq @ (dyd - tr.A1t @ e1t - phi1)))
            g1u1 = self.Lq.T @ (g1s @ u1)
        else:
            u1, g1u1 = np.zeros(0), np.zeros(m)
        dxu1 = g1u1 - a1 * xu1
        dxu = dxu1 + dxu2
        phi2 = np.linalg.solve(  # (9.11), A-34
            W2,
            self._P2inv_P1 @ e1o
            - d.A1 @ (d.A1 @ e1o - e2o)
            + dz
            - W3
            - W1 @ (z + dxu + 0.5 * (W1.T @ (d.P2 @ e2o)))
            + d.A2 @ e2o
            - a1 * dxu1
            - a2 * dxu2
            - a3 * xu2,
        )
        Lb = self.Lbq
        e2t = Lb @ phi1 - Lb @ (dyd - tr.A1t @ e1t)
        if m - q > 0:  # (9.41) / Corollary 9.4.1, A-33, A-35
            br = (
                self._P2tinv_P1t @ e1t
                - Lb
                @ (
                    W3
                    + W2 @ phi2
                    + W1 @ (dxu + 0.5 * (W1.T @ (Lb.T @ (tr.P2t @ e2t))) + z)
                    - ddyd
                    + tr.A1t @ (tr.A1t @ e1t - Lb.T @ e2t)
                )
                + tr.A2t @ e2t
            )
            u2 = self._clip(np.linalg.solve(Lb @ W2 @ g2, br))
        else:
            u2 = np.zeros(0)
        g2u2 = g2 @ u2 if u2.size else np.zeros(m)
        ds = np.concatenate(
            [phi1 + g1u1, phi2 + g2u2, dxu1, dxu2, W2 @ g2u2 - a2 * dxu2 - a3 * xu2, ds_est]
        )
        u = np.concatenate([u1, u2])
        sig = {
            "y": y, "xhat1": xhat1, "v": v, "z": z, "dz": dz, "e1o": e1o, "e2o": e2o,
            "e1t": e1t, "e2t": e2t, "dxu": dxu, "phi2": phi2, "yd": yd,
            "Vo": float(e1o @ d.P1 @ e1o + e2o @ d.P2 @ e2o),
        }  # fmt: skip
        return ds, u, sig
