"""Prediction-based observer of Theorem 7.3.1, (7.8)-(7.14), for ``dx = f(x, t)``, ``y = x1``.

Only ``f1`` (the measured-state dynamics) and its Jacobians are needed, all evaluated at the
measured ``y`` and the estimated ``xhat2`` (A-1).  States (in this order):
``xhat1 (m), xhat2a = [xhat2; xi] (m), omega (m), Omega (m), AIVSDE (4m)`` with
``domega = W_a v`` (A-38), ``v = [0 I] dxhat2a``, ``dOmega = omega`` and the estimator fed with
``r = y + Omega`` (spec 1.4.8), whose output ``z`` estimates ``dy + omega``.

Errors: ``e1 = y - xhat1`` and ``e2 = f1(y, xhat2) + omega + A1 e1 - z``; law (7.13) with the
first bracket ``z`` read as ``dz`` (A-15) and ``(A1 + P1^-1 K)`` (A-18).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from refswarm.agents.control.observers.aivsde import Aivsde, AivsdeGains
from refswarm.agents.control.observers.riccati import bound_lambda, riccati_like

Fn = Callable[[np.ndarray, np.ndarray, float], np.ndarray]


def _zero_wa(m: int, p: int) -> Fn:
    return lambda y, x2, t: np.zeros((m, m - p))


def _zero_w3(m: int) -> Fn:
    return lambda y, x2, t: np.zeros(m)


@dataclass(frozen=True)
class MeasuredModel:
    """What the observer knows: ``f1`` and its Jacobians (7.10) and the completion ``W_a`` (7.9).

    Each callable takes ``(y, xhat2, t)``; ``W1 = df1/dx1`` (m x m), ``W2s = df1/dx2`` (m x p),
    ``W3 = df1/dt`` (m), ``Wa`` (m x (m - p)) with ``[W2s Wa]`` nonsingular.
    """

    m: int
    p: int
    f1: Fn
    W1: Fn
    W2s: Fn
    W3: Fn | None = None
    Wa: Fn | None = None

    def __post_init__(self) -> None:
        if not 0 < self.p <= self.m:
            raise ValueError(f"need 0 < p <= m, got m={self.m}, p={self.p} (m >= n/2)")
        if self.W3 is None:
            object.__setattr__(self, "W3", _zero_w3(self.m))
        if self.Wa is None:
            if self.p != self.m:
                raise ValueError("m > p needs the completion W_a of (7.9)")
            object.__setattr__(self, "Wa", _zero_wa(self.m, self.p))


@dataclass(frozen=True)
class ObserverDesign:
    """Gains of Theorem 7.3.1: ``A1, A2, K`` Hurwitz, ``Q1, Q2 > 0``; root per D-1."""

    A1: np.ndarray
    A2: np.ndarray
    Q1: np.ndarray
    Q2: np.ndarray
    K: np.ndarray
    root: str = "min"
    P1: np.ndarray = field(init=False)
    P2: np.ndarray = field(init=False)
    D: np.ndarray = field(init=False)
    lambda_M: float = field(init=False)

    def __post_init__(self) -> None:
        m = np.atleast_2d(self.A1).shape[0]
        sq = {k: _square(getattr(self, k), m) for k in ("A1", "A2", "Q1", "Q2", "K")}
        for k, v in sq.items():
            object.__setattr__(self, k, v)
        P1 = riccati_like(sq["A1"], np.eye(m), sq["Q1"]).pick(self.root)  # (7.15)
        P2 = riccati_like(sq["A2"], sq["A1"], sq["Q2"]).pick(self.root)  # (7.16)
        object.__setattr__(self, "P1", P1)
        object.__setattr__(self, "P2", P2)
        object.__setattr__(self, "D", np.linalg.solve(P1, sq["K"]))
        q1bar = sq["Q1"] - sq["K"] - sq["K"].T
        object.__setattr__(self, "lambda_M", bound_lambda(P1, q1bar, P2, sq["Q2"]))

    def bound(self, eps_const: float) -> float:
        """Level ``eps * lambda_max(M)`` of the set D of (7.18)."""
        return float(eps_const * self.lambda_M)


def _square(a, m: int) -> np.ndarray:
    a = np.atleast_2d(np.asarray(a, dtype=float))
    if a.shape == (1, 1) and m > 1:
        return a[0, 0] * np.eye(m)
    if a.shape != (m, m):
        raise ValueError(f"expected an {m}x{m} matrix, got {a.shape}")
    return a


class PredictionObserver:
    """Theorem 7.3.1; ``evaluate(t, s, y) -> (ds, signals)``.

    ``printed_sign_a18`` uses the printed (wrong) sign of (7.44), for the as-printed run only.
    """

    def __init__(
        self,
        model: MeasuredModel,
        design: ObserverDesign,
        est: AivsdeGains,
        printed_sign_a18: bool = False,
    ) -> None:
        self.model = model
        self.d = design
        m = model.m
        self.m, self.p = m, model.p
        self.est = Aivsde(est, m)
        self.size = 4 * m + self.est.size
        self._P2inv_P1 = np.linalg.solve(design.P2, design.P1)
        # (7.44) prints (A1 - P1^-1 K); the derivation (7.20) needs "+".  The printed sign
        # is kept as an option only to show that it fails.
        self._A1D = design.A1 - design.D if printed_sign_a18 else design.A1 + design.D

    def initial_state(self, y0, xhat1_0, xhat2_0, z0=None) -> np.ndarray:
        """``xhat1(0)``, ``xhat2a(0) = [xhat2(0); 0]`` (A-40), ``omega = Omega = 0``, ``gamma(0) = y(0)``."""
        m, p = self.m, self.p
        s = np.zeros(self.size)
        s[:m] = xhat1_0
        s[m : m + p] = xhat2_0
        s[4 * m :] = self.est.initial_state(np.asarray(y0, dtype=float), z0)
        return s

    def split(self, s: np.ndarray) -> dict[str, np.ndarray]:
        m, p = self.m, self.p
        return {
            "xhat1": s[:m],
            "xhat2": s[m : m + p],
            "omega": s[2 * m : 3 * m],
            "Omega": s[3 * m : 4 * m],
        }

    def evaluate(self, t: float, s: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, dict]:
        m, p, d, mod = self.m, self.p, self.d, self.model
        xhat1 = s[:m]
        xhat2 = s[m : m + p]
        omega = s[2 * m : 3 * m]
        Omega = s[3 * m : 4 * m]
        ds_est, z, dz = self.est.evaluate(s[4 * m :], y + Omega)
        e1 = y - xhat1
        f1 = mod.f1(y, xhat2, t)
        e2 = f1 + omega + d.A1 @ e1 - z
        W1 = mod.W1(y, xhat2, t)
        Wa = mod.Wa(y, xhat2, t)
        W2 = np.hstack([mod.W2s(y, xhat2, t), Wa])
        br = (
            self._P2inv_P1 @ e1
            - d.A1 @ (self._A1D @ e1 - e2)
            + dz
            + d.A2 @ e2
            - W1 @ (z - omega + 0.5 * (W1.T @ (d.P2 @ e2)))
            - mod.W3(y, xhat2, t)
        )
        dx2a = np.linalg.solve(W2, br)  # (7.13)
        dxhat1 = f1 - d.D @ e1  # (7.8)
        domega = Wa @ dx2a[p:]
        ds = np.concatenate([dxhat1, dx2a, domega, omega, ds_est])
        V = float(e1 @ d.P1 @ e1 + e2 @ d.P2 @ e2)
        sig = {"e1": e1, "e2": e2, "z": z, "dz": dz, "V": V, "xhat1": xhat1.copy()}
        sig.update({"xhat2": xhat2.copy(), "omega": omega.copy(), "W1": W1})
        return ds, sig
