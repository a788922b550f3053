"""TEST ORACLE: the numpy form of the team reference (10.1)-(10.8) that the compiled kernels of
:mod:`refswarm.dynamics.team_reference` replaced (numpy reductions over (n, n) pair arrays, the
condensed ``pdist`` form above ``DENSE_MAX_N``, and a plain per-pair Python loop).  Never used
by a run: the tests compare the kernels against it, the benchmarks time it as the baseline.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import pdist

from refswarm.dynamics.team_reference import ReferenceParameters

#: Distance floor of the force evaluation (docs/ch10-cooperative.md §2.4): only prevents division by zero.
D_FLOOR = 1e-3
#: Above this team size the pair sums use the condensed (upper-triangle) form.
DENSE_MAX_N = 24
_TRI: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def upper_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the pairs ``i < j`` in ``pdist`` order (cached)."""
    tri = _TRI.get(n)
    if tri is None:
        tri = _TRI[n] = np.triu_indices(n, 1)
    return tri


_PAIRS: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
_MASK_CACHE: list = [None, None]


def _pairs(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(i, j, flat index of (i, j), flat index of (j, i))`` of the pairs ``i < j`` (cached)."""
    got = _PAIRS.get(n)
    if got is None:
        ti, tj = upper_pairs(n)
        got = _PAIRS[n] = (ti, tj, ti * n + tj, tj * n + ti)
    return got


def _condensed_mask(pair_mask: np.ndarray, ti: np.ndarray, tj: np.ndarray) -> np.ndarray:
    """``pair_mask[ti, tj]``, cached for the last mask object seen (masks are rebuilt, never
    modified in place, when the active set changes: :class:`refswarm.agents.plan.MissionState`)."""
    if _MASK_CACHE[0] is pair_mask and _MASK_CACHE[1].shape == ti.shape:
        return _MASK_CACHE[1]
    cm = pair_mask[ti, tj]
    _MASK_CACHE[0], _MASK_CACHE[1] = pair_mask, cm
    return cm


def limit_acceleration(
    acc: np.ndarray, vel: np.ndarray, accel_max: float, speed_max: float | None
) -> np.ndarray:
    """Smooth, isotropic limit of the reference acceleration (and, softly, of the speed).

    EXTENSION (not in Chapter 10, whose simulations assume perfect tracking): the
    reference systems are given the vehicles' limits so that what they ask is flyable
    (docs/ch10-cooperative.md §1.6: the separation "can be adjusted in function of the tracking performance").
    With ``a`` the acceleration of (10.1)+(10.4)+(10.7)+(10.8), optionally minus the speed
    governor ``g = accel_max (|v|/v_max)^8 v/|v|`` (negligible below ``v_max``: 4 % of
    ``accel_max`` at 0.67 ``v_max``; it equals ``accel_max`` at ``v_max``),

        a_lim = a' / (1 + (|a'| / a_max)^4)^(1/4),   a' = a - g,

    so ``|a_lim| < a_max`` always, ``a_lim = a (1 - O((|a|/a_max)^4))`` for small ``a``
    (0.3 % smaller at a third of ``a_max``), and the map is C^infinity.  Only
    multiplications, additions, divisions and ``sqrt`` (correctly rounded in IEEE 754) are
    used, in a fixed order, so every replica computes the same bits (docs/ch10-cooperative.md §4.5).  The speed
    limit is soft: under a push much larger than ``a_max`` the speed settles where the
    governor balances it (1.8 ``v_max`` for a push of 100 ``a_max``).
    """
    d = acc.shape[1]
    if speed_max is not None:
        v2 = vel[:, 0] * vel[:, 0]
        for k in range(1, d):
            v2 = v2 + vel[:, k] * vel[:, k]
        r2 = v2 * (1.0 / (speed_max * speed_max))
        r4 = r2 * r2
        # a_max r^8 / |v| = a_max r^7 / v_max (no division by |v|)
        gov = (accel_max / speed_max) * (r4 * r2) * np.sqrt(r2)
        acc = acc - gov[:, None] * vel
    a2 = acc[:, 0] * acc[:, 0]
    for k in range(1, d):
        a2 = a2 + acc[:, k] * acc[:, k]
    q = a2 * (1.0 / (accel_max * accel_max))
    scale = 1.0 / np.sqrt(np.sqrt(1.0 + q * q))
    return acc * scale[:, None]


def pair_potential_zero(alpha: float, beta: float) -> float:
    """Zero-force distance ``d_0 = (beta/|alpha|)^(1/6)`` of (10.7) for ``alpha < 0``."""
    return (beta / abs(alpha)) ** (1.0 / 6.0)


def phi(d: np.ndarray | float, alpha: float, beta) -> np.ndarray:
    """The printed scalar law (10.7), ``alpha/d^6 + beta/d^12`` (positive = repulsive)."""
    inv2 = 1.0 / (np.asarray(d, dtype=float) ** 2)
    inv6 = inv2 * inv2 * inv2
    return alpha * inv6 + beta * inv6 * inv6


def collision_force(
    pos: np.ndarray,
    alpha: float,
    beta,
    r_cut: float,
    pair_mask: np.ndarray,
) -> np.ndarray:
    """Sum of the force-shifted pair forces (10.7) on every reference position.

    Parameters
    ----------
    pos : ndarray (n, dim)
        Reference positions.
    alpha : float
        ``d^-6`` coefficient (negative: Van der Waals-like attraction).
    beta : float or ndarray (n, n)
        ``d^-12`` coefficient, shared or per pair (symmetric).
    r_cut : float
        Cut-off radius; the force is shifted by ``phi(r_cut)`` so it is continuous there.
    pair_mask : ndarray (n, n) of bool
        Pairs that interact (both active, ``i != j``).

    Returns
    -------
    ndarray (n, dim)
        ``f_c,i``; pairwise antisymmetric, so the forces sum to zero (centroid property §2.2).
    """
    n = pos.shape[0]
    rc2 = 1.0 / (r_cut * r_cut)
    rc6 = rc2 * rc2 * rc2
    if n > DENSE_MAX_N:
        # condensed pairs i < j (scipy's pdist, correctly rounded sqrt), then
        # f_i = sum_j w_ij (p_i - p_j) = (sum_j w_ij) p_i - sum_j w_ij p_j
        ti, tj, flat_u, flat_l = _pairs(n)
        d = pdist(pos)
        near = _condensed_mask(pair_mask, ti, tj) & (d < r_cut)
        inv = 1.0 / np.maximum(d, D_FLOOR)
        inv2 = inv * inv
        inv6 = inv2 * inv2 * inv2
        b = beta if np.ndim(beta) == 0 else beta[ti, tj]
        w = (inv6 * (alpha + b * inv6) - (alpha * rc6 + b * (rc6 * rc6))) * inv * near
        W = np.zeros((n, n))  # scipy's squareform(w), without its per-call checks
        Wf = W.reshape(-1)
        Wf[flat_u] = w
        Wf[flat_l] = w
        return W.sum(axis=1)[:, None] * pos - np.einsum("ij,jk->ik", W, pos)
    diff = pos[:, None, :] - pos[None, :, :]
    d2 = np.einsum("ijk,ijk->ij", diff, diff)
    near = pair_mask & (d2 < r_cut * r_cut)
    inv = 1.0 / np.sqrt(np.maximum(d2, D_FLOOR * D_FLOOR))
    inv2 = inv * inv
    inv6 = inv2 * inv2 * inv2
    # phi_s(d) / d = (alpha (d^-6 - rc^-6) + beta (d^-12 - rc^-12)) / d
    phi_s = inv6 * (alpha + beta * inv6) - (alpha * rc6 + beta * (rc6 * rc6))
    w = (phi_s * inv) * near
    return np.einsum("ij,ijk->ik", w, diff)


def closing_damping_force(
    pos: np.ndarray, vel: np.ndarray, c: float, r_damping: float, pair_mask: np.ndarray
) -> np.ndarray:
    """Anticipatory pair term (EXTENSION of (10.7), not in the dissertation).

    ``f_i = sum_j c w(d_ij) max(-s_ij, 0) u_ij`` with the closing rate
    ``s_ij = (v_i - v_j) . u_ij`` (negative when ``i`` and ``j`` approach) and the weight
    ``w = (1 - d^2/r_d^2)^2`` for ``d < r_d`` (C^1 at the cut-off).  It pushes two references
    apart in proportion to how fast they close, from ``r_d`` on, so that references whose
    acceleration is limited (:func:`limit_acceleration`) start braking early enough: the
    position-only law (10.7) is steep only below about 1 m, and a 5 m/s head-on crossing
    needs about 3 m to stop at 2 m/s^2 per vehicle.  Separating pairs are not touched.  The
    pair terms are antisymmetric (``s_ji = s_ij``, ``u_ji = -u_ij``), so the forces sum to
    zero and the centroid property (docs/ch10-cooperative.md §2.2) is kept.
    """
    diff = pos[:, None, :] - pos[None, :, :]
    dv = vel[:, None, :] - vel[None, :, :]
    d2 = np.einsum("ijk,ijk->ij", diff, diff)
    near = pair_mask & (d2 < r_damping * r_damping)
    inv = 1.0 / np.sqrt(np.maximum(d2, D_FLOOR * D_FLOOR))
    s = np.einsum("ijk,ijk->ij", dv, diff) * inv
    u = 1.0 - d2 * (1.0 / (r_damping * r_damping))
    w = (c * (u * u)) * np.maximum(-s, 0.0) * near
    return np.einsum("ij,ijk->ik", w * inv, diff)


def obstacle_force(
    pos: np.ndarray, obstacles: np.ndarray, gamma: float, r_obstacle: float
) -> np.ndarray | None:
    """Sum of the force-shifted obstacle forces (10.8) on every reference position.

    ``gamma (1/d^2 - 1/R_o^2)`` along the unit vector from the obstacle to the reference,
    for ``d < R_o`` (``None`` when no obstacle is in range: the force is zero); ``obstacles``
    is (m, dim) (an a-priori map, activated by the reference's
    own distance, so every replica evaluates it identically: docs/ch10-cooperative.md §2.5).
    """
    if obstacles.shape[0] == 0:
        return None
    diff = pos[:, None, :] - obstacles[None, :, :]
    d2 = diff[..., 0] * diff[..., 0]
    for k in range(1, pos.shape[1]):
        d2 = d2 + diff[..., k] * diff[..., k]
    near = d2 < r_obstacle * r_obstacle
    if not near.any():
        return None  # no obstacle in range: the force is exactly zero
    d2 = np.maximum(d2, D_FLOOR * D_FLOOR)
    mag = gamma * (1.0 / d2 - 1.0 / (r_obstacle * r_obstacle))
    w = np.where(near, mag / np.sqrt(d2), 0.0)
    return np.einsum("ij,ijk->ik", w, diff)


def obstacle_damping_force(
    pos: np.ndarray, vel: np.ndarray, obstacles: np.ndarray, c: float, r_damping: float
) -> np.ndarray:
    """Anticipatory obstacle term (EXTENSION of (10.8)): ``c (1 - d^2/r_d^2)^2 max(-v.u, 0) u``
    for every obstacle within ``r_d``, ``u`` the unit vector from the obstacle to the reference."""
    diff = pos[:, None, :] - obstacles[None, :, :]
    d2 = np.einsum("ijk,ijk->ij", diff, diff)
    near = d2 < r_damping * r_damping
    inv = 1.0 / np.sqrt(np.maximum(d2, D_FLOOR * D_FLOOR))
    s = np.einsum("ik,ijk->ij", vel, diff) * inv
    u = 1.0 - d2 * (1.0 / (r_damping * r_damping))
    w = (c * (u * u)) * np.maximum(-s, 0.0) * near
    return np.einsum("ij,ijk->ik", w * inv, diff)


def team_acceleration(
    X: np.ndarray,
    desired: tuple[np.ndarray, np.ndarray, np.ndarray],
    params: ReferenceParameters,
    beta,
    pair_mask: np.ndarray,
    obstacles: np.ndarray,
) -> np.ndarray:
    """Reference accelerations of (10.1)+(10.4)+(10.7)+(10.8) for the stacked state ``X``,
    limited by :func:`limit_acceleration` when ``params.accel_max`` is set.

    ``X`` is (n, 2 dim) with rows ``[eta_ri, deta_ri]``; ``desired`` is the triple
    ``(eta_d, deta_d, ddeta_d)``, each (n, dim).
    """
    d = params.dim
    pos = X[:, :d]
    vel = X[:, d:]
    pd, vd, ad = desired
    acc = ad + params.damping * (vd - vel) + params.stiffness * (pd - pos)
    acc = acc + collision_force(pos, params.alpha, beta, params.r_cut, pair_mask)
    if params.closing_damping > 0.0:
        acc = acc + closing_damping_force(
            pos, vel, params.closing_damping, params.r_damping, pair_mask
        )
    if obstacles.shape[0]:
        fo = obstacle_force(pos, obstacles, params.gamma, params.r_obstacle)
        if fo is not None:  # skipping "+ 0.0" changes no bit (except -0.0 -> +0.0)
            acc = acc + fo
        if params.obstacle_damping > 0.0:
            acc = acc + obstacle_damping_force(
                pos, vel, obstacles, params.obstacle_damping, params.r_obstacle_damping
            )
    if params.accel_max is not None:
        acc = limit_acceleration(acc, vel, params.accel_max, params.speed_max)
    return acc


def team_rhs(
    X: np.ndarray,
    desired: tuple[np.ndarray, np.ndarray, np.ndarray],
    params: ReferenceParameters,
    beta,
    pair_mask: np.ndarray,
    obstacles: np.ndarray,
) -> np.ndarray:
    """``dX/dt`` of (10.5)-(10.6) (corrected form), shape (n, 2 dim)."""
    d = params.dim
    out = np.empty_like(X)
    out[:, :d] = X[:, d:]
    out[:, d:] = team_acceleration(X, desired, params, beta, pair_mask, obstacles)
    return out


def collision_force_loop(pos, alpha: float, beta, r_cut: float, pair_mask) -> np.ndarray:
    """The same (10.7) as :func:`collision_force`, written as a plain per-pair Python loop.

    Only for the benchmark and as an independent check of the vectorised form.
    """
    n, dim = pos.shape
    out = np.zeros((n, dim))
    rc6 = 1.0 / r_cut**6
    for i in range(n):
        for j in range(n):
            if i == j or not pair_mask[i, j]:
                continue
            dx = [pos[i, k] - pos[j, k] for k in range(dim)]
            d2 = sum(c * c for c in dx)
            if d2 >= r_cut * r_cut:
                continue
            d2 = max(d2, D_FLOOR * D_FLOOR)
            b = beta if np.ndim(beta) == 0 else beta[i, j]
            inv6 = 1.0 / (d2 * d2 * d2)
            ph = alpha * (inv6 - rc6) + b * (inv6 * inv6 - rc6 * rc6)
            w = ph / d2**0.5
            for k in range(dim):
                out[i, k] += w * dx[k]
    return out


def rk4_step(X: np.ndarray, k: int, M, plan) -> tuple[np.ndarray, np.ndarray]:
    """The replica step as it was written before the compiled kernel: ``(X[k+1], k1 acc)``."""
    h = plan.dt
    t = k * h

    def rhs(t, X):
        return team_rhs(X, M.desired(t), plan.params, M.beta(t), M.pair_mask, plan.obstacles)

    k1 = rhs(t, X)
    k2 = rhs(t + 0.5 * h, X + (0.5 * h) * k1)
    k3 = rhs(t + 0.5 * h, X + (0.5 * h) * k2)
    k4 = rhs((k + 1) * h, X + h * k3)
    return X + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), k1[:, plan.dim :]


__all__ = ["ReferenceParameters", "rk4_step"]
