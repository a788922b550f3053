"""Reference model and Riccati/LQR design of Chapter 2, (2.2), (2.6)-(2.7), (2.31).

A :class:`ReferenceModel` holds the known matrices ``A_r``, ``B_r`` (and the input filter time
constant ``T_r`` of the augmented reference (2.31)); :func:`lqr_gain` solves the CARE (2.7)
through python-control and returns ``P`` and ``K = -R2^{-1} B_r^T P`` (2.6).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from refswarm.agents.control.design_cache import cached


class DesignError(ValueError):
    """A controller or reference-model design that cannot work (shape, definiteness, stability)."""


def as_matrix(value, rows: int, cols: int, name: str) -> np.ndarray:
    """``value`` as a float (rows, cols) array; scalars broadcast to ``value * I`` when square."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        if rows != cols:
            raise DesignError(f"{name}: a scalar needs a square shape, asked for {rows}x{cols}")
        return float(arr) * np.eye(rows)
    if arr.ndim == 1 and (rows == 1 or cols == 1) and arr.size == rows * cols:
        arr = arr.reshape(rows, cols)
    if arr.shape != (rows, cols):
        raise DesignError(f"{name} must be {rows}x{cols}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DesignError(f"{name} has non-finite entries")
    return arr


def require_positive_definite(mat: np.ndarray, name: str) -> None:
    """Raise :class:`DesignError` unless the symmetric part of ``mat`` is positive definite."""
    sym = 0.5 * (mat + mat.T)
    if np.min(np.linalg.eigvalsh(sym)) <= 0.0:
        raise DesignError(f"{name} must be positive definite")


def require_hurwitz(mat: np.ndarray, name: str) -> None:
    """Raise :class:`DesignError` unless every eigenvalue of ``mat`` has a negative real part."""
    eig = np.linalg.eigvals(mat)
    if np.max(eig.real) >= 0.0:
        raise DesignError(f"{name} must be Hurwitz; eigenvalues {np.round(eig, 6).tolist()}")


def _solve_care(Ar, Br, R1, R2) -> dict[str, np.ndarray]:
    import control  # imported here: python-control pulls in matplotlib (about 1.5 s, 100 MB)

    P, _, G = control.care(Ar, Br, R1, R2)
    return {"P": np.asarray(0.5 * (P + P.T)), "K": -np.asarray(G)}


def lqr_gain(Ar: np.ndarray, Br: np.ndarray, R1: np.ndarray, R2: np.ndarray):
    """Stabilising CARE solution ``P`` of (2.7) and ``K = -R2^{-1} Br^T P`` of (2.6).

    Uses ``control.care`` (python-control), which agrees with SciPy's solver; through the
    design directory of :mod:`refswarm.agents.control.design_cache` when ``REFSWARM_DESIGNS``
    is set (the launcher's vehicles: solved once, no python-control in a vehicle process).
    """
    out = cached("care", (Ar, Br, R1, R2), lambda: _solve_care(Ar, Br, R1, R2))
    return out["P"], out["K"]


def care_residual(Ar, Br, R1, R2, P) -> float:
    """Infinity norm of the left side of (2.7) at ``P``."""
    res = Ar.T @ P + P @ Ar - P @ Br @ np.linalg.solve(R2, Br.T @ P) + R1
    return float(np.max(np.abs(res)))


@dataclass(frozen=True)
class ReferenceModel:
    """Known reference system (2.31): ``dx_r1 = A_r x_r1 + B_r x_r2``, ``dx_r2 = T_r^{-1}(r - x_r2)``.

    ``A_r`` must be Hurwitz (the reference must converge to the desired trajectory, §3.6).
    """

    Ar: np.ndarray
    Br: np.ndarray
    Tr: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        Ar = np.atleast_2d(np.asarray(self.Ar, dtype=float))
        n = Ar.shape[0]
        if Ar.shape != (n, n):
            raise DesignError(f"A_r must be square, got shape {Ar.shape}")
        Br = np.asarray(self.Br, dtype=float)
        if Br.ndim < 2:
            Br = Br.reshape(n, -1)
        if Br.shape[0] != n:
            raise DesignError(f"B_r must have {n} rows, got shape {Br.shape}")
        m = Br.shape[1]
        Tr = as_matrix(1.0 if self.Tr is None else self.Tr, m, m, "T_r")
        require_hurwitz(Ar, "A_r (reference model)")
        require_positive_definite(Tr, "T_r")
        object.__setattr__(self, "Ar", Ar)
        object.__setattr__(self, "Br", Br)
        object.__setattr__(self, "Tr", Tr)

    @property
    def n(self) -> int:
        return self.Ar.shape[0]

    @property
    def m(self) -> int:
        return self.Br.shape[1]


class ExactInversion:
    """Exact-inversion reference input of docs/ch02-saturation.md §3.6 (flag F17), with ``B_r^+`` computed once.

    ``__call__(x_d, dx_d, ddx_d)`` returns ``(x_r2d, r_d)`` such that ``[x_d; x_r2d]`` solves
    (2.31) with input ``r_d``: ``x_r2d = B_r^+ (dx_d - A_r x_d)`` and ``r_d = x_r2d + T_r dx_r2d``.
    Works on single samples (shape (n,)) or on stacked samples (shape (k, n)).
    """

    def __init__(self, ref: ReferenceModel) -> None:
        self._ArT = ref.Ar.T
        self._BpT = np.linalg.pinv(ref.Br).T
        self._TrT = ref.Tr.T

    def __call__(self, xd, dxd, ddxd) -> tuple[np.ndarray, np.ndarray]:
        xr2d = (dxd - xd @ self._ArT) @ self._BpT
        dxr2d = (ddxd - dxd @ self._ArT) @ self._BpT
        return xr2d, xr2d + dxr2d @ self._TrT


def desired_reference_input(
    ref: ReferenceModel, xd: np.ndarray, dxd: np.ndarray, ddxd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One-off form of :class:`ExactInversion` (docs/ch02-saturation.md §3.6)."""
    return ExactInversion(ref)(np.asarray(xd), np.asarray(dxd), np.asarray(ddxd))
