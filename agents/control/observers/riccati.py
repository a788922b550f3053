"""Riccati-like equations (7.12), (7.15)-(7.16), (8.13)-(8.14), (9.14)-(9.15) and bound constants.

The design equation of Lemma 7.3.1 is ``A^T P + P A + Q + P S S^T P = 0`` with a PLUS sign on the
quadratic term, so a standard (LQR) CARE solver does not apply.  Its solutions come from the
invariant subspaces of the Hamiltonian ``H = [[A, S S^T], [-Q, -A^T]]`` (condition (7.17)): the
stable subspace gives ``P_min`` and the antistable one ``P_max`` (spec ch07-09 section 1.1, D-1).
Example 7.4.3 prints the larger roots, every other example the smaller ones (A-3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from refswarm.agents.control.design_cache import cached


class RiccatiError(ValueError):
    """The Riccati-like equation has no admissible solution for the given data."""


@dataclass(frozen=True)
class RiccatiRoots:
    """Both symmetric solutions of ``A^T P + P A + Q + P S S^T P = 0``."""

    p_min: np.ndarray
    p_max: np.ndarray

    def pick(self, root: str) -> np.ndarray:
        """``"min"`` (stable Hamiltonian subspace) or ``"max"`` (antistable)."""
        if root == "min":
            return self.p_min
        if root == "max":
            return self.p_max
        raise ValueError(f"root must be 'min' or 'max', got {root!r}")


def _mat(a, n: int | None = None) -> np.ndarray:
    m = np.atleast_2d(np.asarray(a, dtype=float))
    if n is not None and m.shape == (1, 1) and n > 1:
        m = m[0, 0] * np.eye(n)
    return m


def residual(A, S, Q, P) -> float:
    """Max-abs residual of (7.12) at ``P``."""
    A, S, Q, P = (_mat(v) for v in (A, S, Q, P))
    return float(np.max(np.abs(A.T @ P + P @ A + Q + P @ S @ S.T @ P)))


def _subspace_solution(H: np.ndarray, n: int, sort: str) -> np.ndarray:
    from scipy.linalg import schur  # design time only: a vehicle process need not load scipy

    _, Z, k = schur(H, output="real", sort=sort)
    if k != n:
        raise RiccatiError(f"Hamiltonian has {k} eigenvalues in the '{sort}' half-plane, need {n}")
    X1, X2 = Z[:n, :n], Z[n:, :n]
    if abs(np.linalg.det(X1)) < 1e-12:
        raise RiccatiError("invariant subspace is not a graph (X1 singular)")
    P = X2 @ np.linalg.inv(X1)
    return 0.5 * (P + P.T)


def riccati_like(A, S, Q, *, tol: float = 1e-8) -> RiccatiRoots:
    """Solve ``A^T P + P A + Q + P S S^T P = 0`` (Lemma 7.3.1) for both roots.

    Raises :class:`RiccatiError` if the Hamiltonian has eigenvalues on the imaginary axis
    (condition (7.17) fails; scalar case: ``q >= a^2 / s^2``) or a residual exceeds ``tol``.
    """
    A = _mat(A)
    n = A.shape[0]
    S = _mat(S, n)
    Q = _mat(Q, n)
    if A.shape != (n, n) or S.shape[0] != n or Q.shape != (n, n):
        raise RiccatiError(f"shapes A{A.shape}, S{S.shape}, Q{Q.shape} do not agree")
    H = np.block([[A, S @ S.T], [-Q, -A.T]])
    eig = np.linalg.eigvals(H)
    # a defective double eigenvalue at 0 is only resolved to ~sqrt(machine eps), hence 1e-6
    if np.min(np.abs(eig.real)) < 1e-6 * max(1.0, np.max(np.abs(eig))):
        raise RiccatiError("Hamiltonian has an eigenvalue on the imaginary axis, (7.17) fails")
    roots = cached(
        "riccati-like",
        (H,),
        lambda: {
            "p_min": _subspace_solution(H, n, "lhp"),
            "p_max": _subspace_solution(H, n, "rhp"),
        },
    )  # solved once per team when REFSWARM_DESIGNS is set (design_cache)
    p_min, p_max = roots["p_min"], roots["p_max"]
    for P in (p_min, p_max):
        r = residual(A, S, Q, P)
        if r > tol * max(1.0, np.max(np.abs(P))):
            raise RiccatiError(f"residual {r:.3g} too large")
    return RiccatiRoots(p_min=p_min, p_max=p_max)


def lyapunov(A, Q) -> np.ndarray:
    """``P`` with ``A^T P + P A + Q = 0`` (the tracking loops, (8.33), (9.42))."""
    A = _mat(A)
    Q = _mat(Q, A.shape[0])
    from scipy.linalg import solve_continuous_lyapunov

    return solve_continuous_lyapunov(A.T, -Q)


def bound_lambda(P1, Q1bar, P2, Q2) -> float:
    """``lambda_max(diag(Q1bar^-1 P1, Q2^-1 P2))`` of (7.18), (8.16), (8.34), (9.17), (9.43).

    The proofs write a *min* whose Lagrange solution is lambda_min; the stated (and correct)
    ultimate-bound level is lambda_max (A-7).  ``Q1bar`` must be positive definite (A-5).
    """
    P1, Q1bar, P2, Q2 = (_mat(v) for v in (P1, Q1bar, P2, Q2))
    if np.min(np.linalg.eigvalsh(0.5 * (Q1bar + Q1bar.T))) <= 0.0:
        raise RiccatiError("Q1bar = Q1 - K - K^T is not positive definite (A-5)")
    lam = [
        np.linalg.eigvals(np.linalg.solve(Q1bar, P1)),
        np.linalg.eigvals(np.linalg.solve(Q2, P2)),
    ]
    return float(max(np.max(np.real(v)) for v in lam))
