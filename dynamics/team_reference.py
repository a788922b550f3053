"""The team reference system of Chapter 10, (10.1)-(10.8), compiled over the team.

Each vehicle ``i`` has a virtual unit-mass vehicle with state ``x_ri = [eta_ri, deta_ri]``
(2-D as in the dissertation, or 3-D).  In the corrected first-order form of (10.5)-(10.6)
(``docs/`` reconstruction: the avoidance terms act on the acceleration)

    d eta_ri / dt  = deta_ri
    d deta_ri / dt = dd eta_di + A_ri (deta_di - deta_ri) + Omega_0i^2 (eta_di - eta_ri)
                     + f_c,i + f_o,i

which is (10.1) driven by the reference input (10.4), ``A_ri = 2 zeta_i omega_0i I`` and
``Omega_0i^2 = omega_0i^2 I`` (10.2).

* Collision force (10.7): ``f_c,i = sum_j phi_s(d_ij) u_ij`` with
  ``phi(d) = alpha/d^6 + beta/d^12`` (positive = repulsive), ``u_ij`` the unit vector from
  ``j`` to ``i``, force-shifted at the cut-off ``r_c``: ``phi_s = phi(d) - phi(r_c)`` for
  ``d < r_c``, 0 beyond.  ``beta`` may differ per pair (a symmetric matrix) so that a task
  can change the spacing of a subset (the investigators' ``beta_inv``).
* Obstacle force (10.8): ``f_o,i = sum_j gamma (1/d_oj^2 - 1/R_o^2) (eta_ri - p_oj)/d_oj`` for
  ``d_oj < R_o`` (force-shifted activation radius).

The hot path is one numba kernel, :func:`rk4_kernel`: the four stages of a classical RK4 step
of the whole team, fused, with pair, damping and obstacle forces and the limits evaluated by
plain loops in a fixed order (pairs ``i < j`` in row order, each pair added to ``i`` and
subtracted from ``j``, so row ``i`` always sums ``j = 0, 1, ..., n-1``; the pairs are visited
through a pair list with a skin that only skips pairs beyond every interaction radius, and a
row's pair weights are computed in vectorised loops, neither of which changes a bit: see
:func:`_pair_forces`).  Determinism contract
(``docs/determinism.md``): no ``fastmath`` (no reassociation, no FMA contraction), no
``parallel``, only ``+ - * /`` and ``sqrt`` (correctly rounded), ``cache=True``.  Two replicas
holding the same state and mission state therefore compute the same bits.  The numpy form this
replaced is kept, as the test oracle only, in ``tests/dynamics/team_reference_oracle.py``.
Inactive (lost) vehicles stay in the arrays and are masked out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from refswarm.dynamics.compiled import export, kernel
from refswarm.dynamics.trajectory_kernel import eval_nodes, log_ramp_k, smoothstep5_k

#: Distance floor of the force evaluation: only prevents division by zero.
D_FLOOR = 1e-3

# indices of the packed float parameters of the kernels (``ReferenceParameters.packed``)
_ALPHA, _RCUT, _CDAMP, _RDAMP, _GAMMA, _ROBST, _AMAX, _VMAX, _ODAMP, _RODAMP = range(10)


@dataclass(frozen=True)
class ReferenceParameters:
    """Static parameters of the team reference systems (10.2)-(10.3), (10.7)-(10.8).

    ``zeta`` and ``omega0`` are per vehicle (shape (n,)); ``alpha`` is shared; the current
    ``beta`` is part of the mission state because a decision may ramp it.
    """

    zeta: np.ndarray
    omega0: np.ndarray
    alpha: float = -0.5
    gamma: float = 8.0
    r_cut: float = 6.0
    r_obstacle: float = 4.0
    dim: int = 2
    accel_max: float | None = None
    speed_max: float | None = None
    closing_damping: float = 0.0
    r_damping: float = 5.0
    obstacle_damping: float = 0.0
    r_obstacle_damping: float = 4.0

    def __post_init__(self) -> None:
        z = np.asarray(self.zeta, dtype=float)
        w = np.asarray(self.omega0, dtype=float)
        if z.shape != w.shape or z.ndim != 1:
            raise ValueError("zeta and omega0 must be vectors of the same length (one per vehicle)")
        if np.any(w <= 0) or np.any(z <= 0):
            raise ValueError("zeta and omega0 must be positive")
        if self.dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {self.dim}")
        for name in ("accel_max", "speed_max"):
            val = getattr(self, name)
            if val is not None and not val > 0:
                raise ValueError(f"{name} must be positive (or None: no limit), got {val!r}")
        if not (self.closing_damping >= 0 and self.r_damping > 0):
            raise ValueError("closing_damping must be >= 0 and r_damping > 0")
        if not (self.obstacle_damping >= 0 and self.r_obstacle_damping > 0):
            raise ValueError("obstacle_damping must be >= 0 and r_obstacle_damping > 0")
        if self.speed_max is not None and self.accel_max is None:
            raise ValueError("speed_max needs accel_max (the governor is scaled by it)")
        object.__setattr__(self, "zeta", z)
        object.__setattr__(self, "omega0", w)
        object.__setattr__(self, "damping", (2.0 * z * w)[:, None])  # A_ri (10.2)
        object.__setattr__(self, "stiffness", (w * w)[:, None])  # Omega_0i^2 (10.2)
        gains = np.ascontiguousarray(np.stack([2.0 * z * w, w * w]))
        object.__setattr__(self, "gains", gains)
        packed = np.array(
            [
                self.alpha,
                self.r_cut,
                self.closing_damping,
                self.r_damping,
                self.gamma,
                self.r_obstacle,
                0.0 if self.accel_max is None else self.accel_max,
                0.0 if self.speed_max is None else self.speed_max,
                self.obstacle_damping,
                self.r_obstacle_damping,
            ]
        )
        object.__setattr__(self, "packed", packed)

    @property
    def n(self) -> int:
        return int(self.zeta.size)

    @property
    def limited(self) -> bool:
        return self.accel_max is not None


# ------------------------------------------------------------------ compiled kernels
#: Skin of the pair list (:func:`_build_pairs`), as a fraction of the largest interaction
#: radius: the list holds the pairs closer than ``(1 + PAIR_SKIN) r_max`` when it was built and
#: stays valid while no reference has moved more than ``0.45 PAIR_SKIN r_max`` since.
PAIR_SKIN = 1.0 / 24.0


@kernel
def _interaction_r2(fpar):  # pragma: no cover - compiled
    """Squared radius beyond which a pair contributes nothing: ``r_cut``, or the damping
    radius if the closing damping is on and reaches further."""
    rcut2 = fpar[_RCUT] * fpar[_RCUT]
    if fpar[_CDAMP] > 0.0:
        return max(rcut2, fpar[_RDAMP] * fpar[_RDAMP])
    return rcut2


@kernel
def _build_pairs(pos, r2list, ref, plist):  # pragma: no cover - compiled
    """The pair list at ``pos``: ``plist[i] .. plist[i + 1]`` index the entries of
    ``plist`` that hold the ``j > i``, ascending, with ``|pos_i - pos_j|^2 < r2list`` (or
    not comparable: NaN); ``ref`` receives ``pos`` (where the list was built)."""
    n, dim = pos.shape
    three = dim == 3
    c = n + 1
    plist[0] = c
    for i in range(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2] if three else 0.0
        # branch-free: every j is written, the count advances only for a listed one (the
        # slot ``c`` is always inside ``plist``: at most one entry per pair before it)
        for j in range(i + 1, n):
            ex = xi - pos[j, 0]
            ey = yi - pos[j, 1]
            d2 = ex * ex + ey * ey
            if three:
                ez = zi - pos[j, 2]
                d2 += ez * ez
            plist[c] = j
            c += 0 if d2 >= r2list else 1
        plist[i + 1] = c
    for i in range(n):
        for k in range(dim):
            ref[i, k] = pos[i, k]


@kernel(inline=True)
def _refresh_pairs(pos, fpar, ref, plist):  # pragma: no cover - compiled
    """Rebuild the pair list unless every reference has moved, relative to the team's mean
    displacement ``c`` since the build, by at most the skin's margin (a NaN anywhere, e.g. a
    list never built, rebuilds).

    A pair left out was at least ``(1 + s) r_max`` apart at the build; its two ends have moved
    ``c + e_i`` and ``c + e_j`` with ``|e_i|, |e_j| <= 0.45 s r_max``, so it is now more than
    ``(1 + 0.1 s) r_max`` apart: beyond every interaction radius.  The list only skips pairs
    whose term is exactly zero, so the forces do not depend on when it was built.
    """
    r2 = _interaction_r2(fpar)
    r = math.sqrt(r2)
    thr = 0.45 * PAIR_SKIN * r
    thr2 = thr * thr
    n, dim = pos.shape
    cx = 0.0
    cy = 0.0
    cz = 0.0
    for i in range(n):
        cx += pos[i, 0] - ref[i, 0]
        cy += pos[i, 1] - ref[i, 1]
        if dim == 3:
            cz += pos[i, 2] - ref[i, 2]
    cx /= n
    cy /= n
    cz /= n
    for i in range(n):
        ex = (pos[i, 0] - ref[i, 0]) - cx
        ey = (pos[i, 1] - ref[i, 1]) - cy
        d2 = ex * ex + ey * ey
        if dim == 3:
            ez = (pos[i, 2] - ref[i, 2]) - cz
            d2 += ez * ez
        if not d2 <= thr2:
            rl = (1.0 + PAIR_SKIN) * r
            _build_pairs(pos, rl * rl, ref, plist)
            return


#: number of scratch rows of the pair kernel (:func:`pair_scratch`)
PAIR_ROWS = 10
#: the scratch row flagging the rows ``i`` whose pairs ``j > i`` are all unmasked
_FULL_ROW = 9


def pair_scratch(n: int) -> np.ndarray:
    """The pair kernel's scratch, ``(PAIR_ROWS, n)`` zeros: the rows ``pos_i - pos_j`` (3),
    ``vel_i - vel_j`` (3), ``beta_ij``, the mask, the weights, and the unmasked-row flags of
    :func:`_flag_full_rows` (all 0: every row reads the mask; no rows below ``LIST_MIN_N``)."""
    return np.zeros((PAIR_ROWS, n if n >= LIST_MIN_N else 0))


@kernel(inline=True)
def _flag_full_rows(mask, scr):  # pragma: no cover - compiled
    """``scr[_FULL_ROW, i] = 1`` if every pair ``(i, j > i)`` is unmasked, else 0: such a row
    skips the mask (the same bits: a mask of ones selects every weight).  Once per call of a
    kernel whose mask is fixed for the call; an integer count, so the loop vectorises."""
    n = mask.shape[0]
    if scr.shape[1] < n:
        return
    flags = scr[_FULL_ROW]
    for i in range(n):
        c = 0
        for j in range(i + 1, n):
            c += 1 if mask[i, j] else 0
        flags[i] = 1.0 if c == n - i - 1 else 0.0


#: rows with fewer listed pairs than this take the scalar per-pair form (same bits)
SHORT_ROW = 8
#: teams smaller than this take the scalar form over all pairs ``j > i`` (no list: same bits)
LIST_MIN_N = 24


@kernel(inline=True)
def _vdw_weight(inv: float, alpha: float, b: float, shift: float) -> float:  # pragma: no cover
    """The weight of one pair's force (10.7), ``f = w (pos_i - pos_j)``, from ``inv = 1/d``:
    ``(alpha d^-6 + b d^-12 - shift) / d``, ``shift`` the same at the cut-off radius (so the
    force is continuous there)."""
    inv2 = inv * inv
    inv6 = inv2 * inv2 * inv2
    return (inv6 * (alpha + b * inv6) - shift) * inv


@kernel(inline=True)
def _short_row(
    i, s0, m, direct, pos, vel, alpha, beta, b, shift, rc6, rcut2, c_damp, rd2, mask, plist, out
):  # pragma: no cover
    """Row ``i`` of :func:`_pair_forces` pair by pair (a short row, or a small team: the
    vector loops' set-up would cost more than they save); the same operations, the same order,
    skipped pairs adding nothing instead of an exact zero.  ``direct``: the pairs are
    ``j = s0 .. s0 + m - 1`` (no list), else the list's entries ``s0 .. s0 + m - 1``."""
    three = pos.shape[1] == 3
    damp = c_damp > 0.0
    shared = beta.shape[0] == 1
    r2max = max(rcut2, rd2) if damp else rcut2
    ird2 = 1.0 / rd2
    xi = pos[i, 0]
    yi = pos[i, 1]
    zi = pos[i, 2] if three else 0.0
    ax = out[i, 0]
    ay = out[i, 1]
    az = out[i, 2] if three else 0.0
    for p in range(s0, s0 + m):
        j = p if direct else plist[p]
        dx = xi - pos[j, 0]
        dy = yi - pos[j, 1]
        dz = 0.0
        d2 = dx * dx + dy * dy
        if three:
            dz = zi - pos[j, 2]
            d2 += dz * dz
        if d2 >= r2max or not mask[i, j]:
            continue
        inv = 1.0 / max(math.sqrt(d2), D_FLOOR)
        w = 0.0
        if d2 < rcut2:
            if shared:
                w = _vdw_weight(inv, alpha, b, shift)
            else:
                bij = beta[i, j]
                w = _vdw_weight(inv, alpha, bij, alpha * rc6 + bij * (rc6 * rc6))
        if damp and d2 < rd2:
            s = (vel[i, 0] - vel[j, 0]) * dx + (vel[i, 1] - vel[j, 1]) * dy
            if three:
                s += (vel[i, 2] - vel[j, 2]) * dz
            s *= inv
            if s < 0.0:
                u = 1.0 - d2 * ird2
                w += (c_damp * (u * u)) * (-s) * inv
        fx = w * dx
        fy = w * dy
        ax += fx
        out[j, 0] -= fx
        ay += fy
        out[j, 1] -= fy
        if three:
            fz = w * dz
            az += fz
            out[j, 2] -= fz
    out[i, 0] = ax
    out[i, 1] = ay
    if three:
        out[i, 2] = az


@kernel(inline=True)
def _pair_forces(
    pos, vel, alpha, beta, r_cut, c_damp, r_damp, mask, plist, scr, out
):  # pragma: no cover
    """``out += f_c`` (10.7) and, if ``c_damp > 0``, the closing damping, over the pair list.

    ``beta`` is (1, 1) (shared) or (n, n) (per pair, symmetric: the upper triangle is read).
    ``plist`` is a pair list (:func:`_build_pairs`) holding every pair within the interaction
    radius; ``scr`` the scratch of :func:`pair_scratch`.  Row by row: the listed pairs'
    differences are gathered side by side; their weights ``w`` (force on ``i`` =
    ``w (pos_i - pos_j)``; 0 out of range or masked) are computed in a plain loop without a
    reduction (vectorised: each lane does the IEEE operations of the scalar per-pair form, so
    the bits do not depend on the vector width); then they are summed in the fixed order:
    pairs ``i < j``, ``j`` ascending, each pair's force added to row ``i`` and subtracted from
    row ``j``, so row ``i`` sums ``j = 0, 1, ..., n - 1`` in that order.  A listed pair out of
    range adds an exact zero (``out`` never holds ``-0.0``: see :func:`_acceleration`), so the
    list changes no bit.  A row that ``scr``'s flags (:func:`_flag_full_rows`) mark as fully
    unmasked does not read the mask.  (One function body: numba reference-counts the arrays
    passed to a call, which per row would cost more than the row.)
    """
    n, dim = pos.shape
    three = dim == 3
    rc2 = 1.0 / (r_cut * r_cut)
    rc6 = rc2 * rc2 * rc2
    rcut2 = r_cut * r_cut
    damp = c_damp > 0.0
    rd2 = r_damp * r_damp
    ird2 = 1.0 / rd2
    shared = beta.shape[0] == 1
    b = beta[0, 0]
    shift = alpha * rc6 + b * (rc6 * rc6)
    fast = shared and not damp and not three
    if n < LIST_MIN_N:
        for i in range(n):
            _short_row(
                i,
                i + 1,
                n - i - 1,
                True,
                pos,
                vel,
                alpha,
                beta,
                b,
                shift,
                rc6,
                rcut2,
                c_damp,
                rd2,
                mask,
                plist,
                out,
            )
        return
    dx = scr[0]
    dy = scr[1]
    dz = scr[2]  # stays 0 in 2-D: the general loop then adds exact zeros
    dvx = scr[3]
    dvy = scr[4]
    dvz = scr[5]  # idem
    bij = scr[6]
    mij = scr[7]
    w = scr[8]
    full = scr[_FULL_ROW]
    for i in range(n):
        s0 = plist[i]
        m = plist[i + 1] - s0
        if m == 0:
            continue
        if m < SHORT_ROW:
            _short_row(
                i,
                s0,
                m,
                False,
                pos,
                vel,
                alpha,
                beta,
                b,
                shift,
                rc6,
                rcut2,
                c_damp,
                rd2,
                mask,
                plist,
                out,
            )
            continue
        xi = pos[i, 0]
        yi = pos[i, 1]
        for q in range(m):
            j = plist[s0 + q]
            dx[q] = xi - pos[j, 0]
            dy[q] = yi - pos[j, 1]
        if fast and full[i] != 0.0:
            # the common row: shared beta, 2-D, no damping, nothing masked
            for q in range(m):
                ex = dx[q]
                ey = dy[q]
                d2 = ex * ex + ey * ey
                f = _vdw_weight(1.0 / max(math.sqrt(d2), D_FLOOR), alpha, b, shift)
                w[q] = f if d2 < rcut2 else 0.0
        elif fast:
            for q in range(m):
                mij[q] = 1.0 if mask[i, plist[s0 + q]] else 0.0
            for q in range(m):
                ex = dx[q]
                ey = dy[q]
                d2 = ex * ex + ey * ey
                f = _vdw_weight(1.0 / max(math.sqrt(d2), D_FLOOR), alpha, b, shift)
                w[q] = f if (d2 < rcut2) & (mij[q] != 0.0) else 0.0
        else:
            for q in range(m):
                mij[q] = 1.0 if mask[i, plist[s0 + q]] else 0.0
            if three:
                zi = pos[i, 2]
                for q in range(m):
                    dz[q] = zi - pos[plist[s0 + q], 2]
            if damp:
                ui = vel[i, 0]
                vi = vel[i, 1]
                for q in range(m):
                    j = plist[s0 + q]
                    dvx[q] = ui - vel[j, 0]
                    dvy[q] = vi - vel[j, 1]
                if three:
                    wi = vel[i, 2]
                    for q in range(m):
                        dvz[q] = wi - vel[plist[s0 + q], 2]
            else:
                for q in range(m):
                    dvx[q] = 0.0
                    dvy[q] = 0.0
            if shared:
                for q in range(m):
                    bij[q] = b
            else:
                for q in range(m):
                    bij[q] = beta[i, plist[s0 + q]]
            # 2-D: dz and dvz are 0, so the third terms add exact zeros (d2 >= 0; a -0.0
            # closing rate becomes +0.0, which is not < 0 either)
            for q in range(m):
                ex = dx[q]
                ey = dy[q]
                ez = dz[q]
                d2 = ex * ex + ey * ey + ez * ez
                iv = 1.0 / max(math.sqrt(d2), D_FLOOR)
                bb = bij[q]
                f = _vdw_weight(iv, alpha, bb, alpha * rc6 + bb * (rc6 * rc6))
                f = f if d2 < rcut2 else 0.0
                sd = (dvx[q] * ex + dvy[q] * ey + dvz[q] * ez) * iv
                u = 1.0 - d2 * ird2
                g = f + (c_damp * (u * u)) * (-sd) * iv
                f = g if damp & (d2 < rd2) & (sd < 0.0) else f
                w[q] = f if mij[q] != 0.0 else 0.0
        # the fixed-order sums; row i's in registers (the same additions in the same order
        # as into out[i]: out[i] already holds the terms of the pairs (j, i), j < i)
        ax = out[i, 0]
        ay = out[i, 1]
        if three:
            az = out[i, 2]
            for q in range(m):
                j = plist[s0 + q]
                fx = w[q] * dx[q]
                fy = w[q] * dy[q]
                fz = w[q] * dz[q]
                ax += fx
                out[j, 0] -= fx
                ay += fy
                out[j, 1] -= fy
                az += fz
                out[j, 2] -= fz
            out[i, 2] = az
        else:
            for q in range(m):
                j = plist[s0 + q]
                fx = w[q] * dx[q]
                fy = w[q] * dy[q]
                ax += fx
                out[j, 0] -= fx
                ay += fy
                out[j, 1] -= fy
        out[i, 0] = ax
        out[i, 1] = ay


@kernel
def _obstacle_forces(
    pos, vel, obstacles, gamma, r_obstacle, c_damp, r_damp, out
):  # pragma: no cover
    """``out += f_o`` (10.8) and, if ``c_damp > 0``, the approach damping
    (:func:`obstacle_damping_force`), obstacles in their order for every reference."""
    n, dim = pos.shape
    ro2 = r_obstacle * r_obstacle
    iro2 = 1.0 / ro2
    damp = c_damp > 0.0
    rd2 = r_damp * r_damp
    ird2 = 1.0 / rd2
    r2max = max(ro2, rd2) if damp else ro2
    for i in range(n):
        for o in range(obstacles.shape[0]):
            d2 = 0.0
            for k in range(dim):
                dx = pos[i, k] - obstacles[o, k]
                d2 += dx * dx
            if d2 >= r2max:
                continue
            d2 = max(d2, D_FLOOR * D_FLOOR)
            w = 0.0
            if d2 < ro2:
                w = gamma * (1.0 / d2 - iro2) / math.sqrt(d2)
            if damp and d2 < rd2:
                inv = 1.0 / math.sqrt(d2)
                s = 0.0
                for k in range(dim):
                    s += vel[i, k] * (pos[i, k] - obstacles[o, k])
                s *= inv
                if s < 0.0:
                    u = 1.0 - d2 * ird2
                    w += (c_damp * (u * u)) * (-s) * inv
            for k in range(dim):
                out[i, k] += w * (pos[i, k] - obstacles[o, k])


@kernel
def _limit(acc, vel, accel_max, speed_max):  # pragma: no cover
    """In place: :func:`limit_acceleration` (``speed_max <= 0``: no speed governor)."""
    n, dim = acc.shape
    iam2 = 1.0 / (accel_max * accel_max)
    for i in range(n):
        if speed_max > 0.0:
            v2 = 0.0
            for k in range(dim):
                v2 += vel[i, k] * vel[i, k]
            r2 = v2 * (1.0 / (speed_max * speed_max))
            r4 = r2 * r2
            gov = (accel_max / speed_max) * (r4 * r2) * math.sqrt(r2)
            for k in range(dim):
                acc[i, k] = acc[i, k] - gov * vel[i, k]
        a2 = 0.0
        for k in range(dim):
            a2 += acc[i, k] * acc[i, k]
        q = a2 * iam2
        scale = 1.0 / math.sqrt(math.sqrt(1.0 + q * q))
        for k in range(dim):
            acc[i, k] = acc[i, k] * scale


@kernel(inline=True)
def _acceleration(
    X, dim, des, gains, fpar, beta, mask, obstacles, pref, plist, sc, acc
):  # pragma: no cover
    """``acc`` = (10.1)+(10.4)+(10.7)+(10.8) (+ damping, limits) at the stacked state ``X``.

    ``des`` is (3, n, dim): desired position, velocity, acceleration; ``pref``, ``plist`` the
    pair list and where it was built (:func:`_refresh_pairs` keeps it valid), ``sc`` the pair
    scratch.  The desired terms are normalised by ``+ 0.0`` (``-0.0`` becomes ``+0.0``, every
    other value is unchanged), so the pair sums never hold ``-0.0`` and adding a zero pair
    term is exact whatever its sign.
    """
    n = X.shape[0]
    pos = X[:, :dim]
    vel = X[:, dim:]
    for i in range(n):
        a_i = gains[0, i]
        w2 = gains[1, i]
        for k in range(dim):
            acc[i, k] = (
                des[2, i, k] + a_i * (des[1, i, k] - vel[i, k]) + w2 * (des[0, i, k] - pos[i, k])
            ) + 0.0
    if n >= LIST_MIN_N:
        _refresh_pairs(pos, fpar, pref, plist)
    _pair_forces(
        pos, vel, fpar[_ALPHA], beta, fpar[_RCUT], fpar[_CDAMP], fpar[_RDAMP], mask, plist, sc, acc
    )
    if obstacles.shape[0] > 0:
        _obstacle_forces(
            pos, vel, obstacles, fpar[_GAMMA], fpar[_ROBST], fpar[_ODAMP], fpar[_RODAMP], acc
        )
    if fpar[_AMAX] > 0.0:
        _limit(acc, vel, fpar[_AMAX], fpar[_VMAX])


@kernel(inline=True)
def _rk4(
    X, h, des, gains, fpar, betas, mask, obstacles, X_new, acc0, ks, Xs, acc, pref, plist, sc
):  # pragma: no cover
    """:func:`rk4_kernel` on caller-supplied scratch: ``ks`` (4, n, 2 dim) holds the stage
    derivatives, ``Xs`` (n, 2 dim) the stage state, ``acc`` (n, dim) the stage accelerations."""
    n, m = X.shape
    dim = m // 2
    for s in range(4):
        if s == 0:
            Xs[:, :] = X
        else:
            c = h if s == 3 else 0.5 * h
            kp = ks[s - 1]
            for i in range(n):
                for k in range(m):
                    Xs[i, k] = X[i, k] + c * kp[i, k]
        e = 0 if s == 0 else (2 if s == 3 else 1)
        _acceleration(Xs, dim, des[e], gains, fpar, betas[e], mask, obstacles, pref, plist, sc, acc)
        kc = ks[s]
        for i in range(n):
            for k in range(dim):
                kc[i, k] = Xs[i, dim + k]
                kc[i, dim + k] = acc[i, k]
    h6 = h / 6.0
    k1 = ks[0]
    k2 = ks[1]
    k3 = ks[2]
    k4 = ks[3]
    for i in range(n):
        for k in range(m):
            X_new[i, k] = X[i, k] + h6 * (((k1[i, k] + 2.0 * k2[i, k]) + 2.0 * k3[i, k]) + k4[i, k])
        for k in range(dim):
            acc0[i, k] = k1[i, dim + k]


@kernel
def rk4_kernel(X, h, des, gains, fpar, betas, mask, obstacles, X_new, acc0):  # pragma: no cover
    """One classical RK4 step of the team, ``X_new = X + h/6 (k1 + 2 k2 + 2 k3 + k4)``.

    ``des`` is (3, 3, n, dim): the desired triple at ``t``, ``t + h/2`` and ``t + h``;
    ``betas`` is (3, 1, 1) or (3, n, n): ``beta`` at the same three times.  ``acc0`` receives
    the accelerations of the first stage (the reference acceleration at ``t``).
    """
    n, m = X.shape
    ks = np.empty((4, n, m))
    Xs = np.empty((n, m))
    acc = np.empty((n, m // 2))
    pref = np.full((n, m // 2), np.nan)
    plist = np.empty(n + 1 + n * (n - 1) // 2, dtype=np.int32)
    sc = np.zeros((PAIR_ROWS, n if n >= LIST_MIN_N else 0))
    _rk4(X, h, des, gains, fpar, betas, mask, obstacles, X_new, acc0, ks, Xs, acc, pref, plist, sc)


#: indices of ``ramp`` (:func:`team_steps`): the shared beta's log-ramp, how pairs scale it
#: (0: not, shared beta; 1: by the constant ``S1``; 2: log-ramped from ``S0`` to ``S1``) and the
#: scale ramp's start and duration
_B_START, _B_DUR, _B_FROM, _B_TO, _S_MODE, _S_START, _S_DUR = range(7)
_STEPS_SIGNATURE = (
    "void(f8[:, :, ::1], i8, i8, f8, f8[:, ::1], f8[::1], f8[::1], f8[:, ::1], f8[:, ::1],"
    " b1[:, ::1], f8[:, ::1], i8[:, ::1], f8[::1], i8[::1], f8[:, :, :, ::1], f8[:, ::1],"
    " f8[:, ::1], i4[::1])"
)


@kernel
def _betas_at(t, ramp, S0, S1, out):  # pragma: no cover
    """``beta(t)`` into ``out`` ((1, 1) shared, or (n, n)): :meth:`MissionState.beta` with the
    scale ramp ``exp(ln S0 + (ln S1 - ln S0) sigma(u))`` of docs/ch10-cooperative.md §3.1."""
    b = log_ramp_k(t, ramp[_B_START], ramp[_B_DUR], ramp[_B_FROM], ramp[_B_TO])
    mode = ramp[_S_MODE]
    if mode == 0.0:
        out[0, 0] = b
        return
    s = ramp[_S_START]
    T = ramp[_S_DUR]
    n = out.shape[0]
    if mode == 1.0 or T <= 0.0 or t >= s + T:
        for i in range(n):
            for j in range(n):
                out[i, j] = b * S1[i, j]
    elif t <= s:
        for i in range(n):
            for j in range(n):
                out[i, j] = b * S0[i, j]
    else:
        u = smoothstep5_k((t - s) / T)[0]
        for i in range(n):
            for j in range(n):
                l0 = math.log(S0[i, j])
                out[i, j] = b * math.exp(l0 + (math.log(S1[i, j]) - l0) * u)


@export("team_steps", _STEPS_SIGNATURE)
@kernel
def team_steps(
    hist,
    k0,
    nsteps,
    h,
    gains,
    fpar,
    ramp,
    S0,
    S1,
    mask,
    obstacles,
    nodes,
    q,
    roots,
    ext,
    acc0,
    pref,
    plist,
):  # pragma: no cover
    """``nsteps`` RK4 steps of the team from ``X[k0]``, the whole step compiled.

    ``hist`` (H + 1, n, 2 dim) is the replica's ring of states: ``X[k]`` is ``hist[k % (H +
    1)]``; each step reads its slot and writes the next.  The desired triples of (10.4) at
    the stage times ``t_k``, ``t_k + h/2``, ``t_{k+1}`` (``t`` from the integer tick) come from
    the trajectory program ``nodes, q, roots`` (:mod:`refswarm.dynamics.trajectory_kernel`;
    ``ext`` (3, E, 3, dim) holds its Python-evaluated nodes at the three times, then
    ``nsteps`` is 1), each value at ``t_{k+1}`` reused as the next step's ``t_k``.  ``beta``
    at the same times is :func:`_betas_at` of ``ramp``, ``S0``, ``S1`` (the pair scales, (n, n),
    or (1, 1) when unused).  ``acc0`` receives the reference accelerations at the last step's
    ``t_k``.  ``pref`` (n, dim) and ``plist`` (n + 1 + n (n - 1) / 2,) hold the caller's pair
    list (:func:`_refresh_pairs`; ``pref`` all NaN: not built yet), a cache that changes no
    result.
    """
    H1, n, m = hist.shape
    dim = m // 2
    nodeout = np.empty((max(nodes.shape[0], 1), 3, dim))
    des = np.empty((3, 3, n, dim))
    ks = np.empty((4, n, m))
    Xs = np.empty((n, m))
    acc = np.empty((n, dim))
    sc = np.zeros((PAIR_ROWS, n if n >= LIST_MIN_N else 0))
    _flag_full_rows(mask, sc)
    nb = 1 if ramp[_S_MODE] == 0.0 else n
    betas = np.empty((3, nb, nb))
    for step in range(nsteps):
        k = k0 + step
        for e in range(3):
            if e == 0 and step > 0:
                des[0, :, :, :] = des[2]
                betas[0, :, :] = betas[2]
                continue
            t = k * h if e == 0 else (k * h + 0.5 * h if e == 1 else (k + 1) * h)
            eval_nodes(t, nodes, q, dim, ext[e], nodeout)
            de = des[e]
            for i in range(n):
                r = nodeout[roots[i]]
                for c in range(3):
                    for kk in range(dim):
                        de[c, i, kk] = r[c, kk]
            _betas_at(t, ramp, S0, S1, betas[e])
        _rk4(
            hist[k % H1],
            h,
            des,
            gains,
            fpar,
            betas,
            mask,
            obstacles,
            hist[(k + 1) % H1],
            acc0,
            ks,
            Xs,
            acc,
            pref,
            plist,
            sc,
        )


# ------------------------------------------------------------------ array API
def _beta_array(beta) -> np.ndarray:
    if np.ndim(beta) == 0:
        return np.full((1, 1), float(beta))
    return np.ascontiguousarray(beta, dtype=float)


def _mask(pair_mask: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(pair_mask, dtype=np.bool_)


def pair_list(n: int, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """An empty pair list for an ``n``-vehicle team (``pref``, ``plist`` of :func:`team_steps`):
    built by the kernel on first use, rebuilt when a reference has moved too far."""
    return np.full((n, dim), np.nan), np.empty(n + 1 + n * (n - 1) // 2, dtype=np.int32)


def _all_pairs(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pair list holding every pair and a pair scratch (for the one-off evaluations)."""
    ref, plist = pair_list(pos.shape[0], pos.shape[1])
    _build_pairs(pos, np.inf, ref, plist)
    return plist, pair_scratch(pos.shape[0])


def limit_acceleration(
    acc: np.ndarray, vel: np.ndarray, accel_max: float, speed_max: float | None
) -> np.ndarray:
    """Smooth, isotropic limit of the reference acceleration (and, softly, of the speed).

    EXTENSION (not in Chapter 10, whose simulations assume perfect tracking): the
    reference systems are given the vehicles' limits so that what they ask is flyable
    (the separation "can be adjusted in function of the tracking performance", §10.3).
    With ``a`` the acceleration of (10.1)+(10.4)+(10.7)+(10.8), optionally minus the speed
    governor ``g = accel_max (|v|/v_max)^8 v/|v|`` (negligible below ``v_max``: 4 % of
    ``accel_max`` at 0.67 ``v_max``; it equals ``accel_max`` at ``v_max``),

        a_lim = a' / (1 + (|a'| / a_max)^4)^(1/4),   a' = a - g,

    so ``|a_lim| < a_max`` always, ``a_lim = a (1 - O((|a|/a_max)^4))`` for small ``a``
    (0.3 % smaller at a third of ``a_max``), and the map is C^infinity.  Only
    multiplications, additions, divisions and ``sqrt`` (correctly rounded in IEEE 754) are
    used, in a fixed order, so every replica computes the same bits.  The speed limit is soft:
    under a push much larger than ``a_max`` the speed settles where the governor balances it
    (1.8 ``v_max`` for a push of 100 ``a_max``).
    """
    out = np.array(acc, dtype=float, order="C")
    _limit(out, np.ascontiguousarray(vel, dtype=float), float(accel_max), float(speed_max or 0.0))
    return out


def pair_potential_zero(alpha: float, beta: float) -> float:
    """Zero-force distance ``d_0 = (beta/|alpha|)^(1/6)`` of (10.7) for ``alpha < 0``."""
    return (beta / abs(alpha)) ** (1.0 / 6.0)


def phi(d: np.ndarray | float, alpha: float, beta) -> np.ndarray:
    """The printed scalar law (10.7), ``alpha/d^6 + beta/d^12`` (positive = repulsive)."""
    inv2 = 1.0 / (np.asarray(d, dtype=float) ** 2)
    inv6 = inv2 * inv2 * inv2
    return alpha * inv6 + beta * inv6 * inv6


def collision_force(
    pos: np.ndarray, alpha: float, beta, r_cut: float, pair_mask: np.ndarray
) -> np.ndarray:
    """Sum of the force-shifted pair forces (10.7) on every reference position, (n, dim).

    ``beta`` is shared (a float) or per pair (a symmetric (n, n) array); ``pair_mask`` (n, n)
    marks the pairs that interact (both active, ``i != j``).  Pairwise antisymmetric, so the
    forces sum to zero (the centroid property of §10.2).
    """
    pos = np.ascontiguousarray(pos, dtype=float)
    out = np.zeros_like(pos)
    vel = np.zeros_like(pos)
    _pair_forces(
        pos,
        vel,
        float(alpha),
        _beta_array(beta),
        float(r_cut),
        0.0,
        1.0,
        _mask(pair_mask),
        *_all_pairs(pos),
        out,
    )
    return out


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
    zero and the centroid property is kept.
    """
    pos = np.ascontiguousarray(pos, dtype=float)
    out = np.zeros_like(pos)
    # alpha = beta = 0: the (10.7) weight is exactly 0, only the damping is added
    _pair_forces(
        pos,
        np.ascontiguousarray(vel, dtype=float),
        0.0,
        np.zeros((1, 1)),
        1.0,
        float(c),
        float(r_damping),
        _mask(pair_mask),
        *_all_pairs(pos),
        out,
    )
    return out


def obstacle_force(
    pos: np.ndarray, obstacles: np.ndarray, gamma: float, r_obstacle: float
) -> np.ndarray:
    """Sum of the force-shifted obstacle forces (10.8) on every reference position.

    ``gamma (1/d^2 - 1/R_o^2)`` along the unit vector from the obstacle to the reference,
    for ``d < R_o``; ``obstacles`` is (m, dim) (an a-priori map, activated by the reference's
    own distance, so every replica evaluates it identically).
    """
    pos = np.ascontiguousarray(pos, dtype=float)
    out = np.zeros_like(pos)
    obst = np.ascontiguousarray(obstacles, dtype=float).reshape(-1, pos.shape[1])
    _obstacle_forces(pos, np.zeros_like(pos), obst, float(gamma), float(r_obstacle), 0.0, 1.0, out)
    return out


def obstacle_damping_force(
    pos: np.ndarray, vel: np.ndarray, obstacles: np.ndarray, c: float, r_damping: float
) -> np.ndarray:
    """Anticipatory obstacle term (EXTENSION of (10.8), not in the dissertation).

    ``f_i = sum_j c w(d_ij) max(-s_ij, 0) u_ij`` with ``u_ij`` the unit vector from obstacle
    ``j`` to reference ``i``, the approach rate ``s_ij = v_i . u_ij`` (negative when ``i``
    heads for the obstacle) and ``w = (1 - d^2/r_d^2)^2`` for ``d < r_d`` (C^1 at the
    cut-off).  The obstacle law (10.8) is steep only within about 1 m, so a reference that
    grazes an obstacle at speed is turned by a short, large acceleration (16 m/s^2 measured
    with target-detection-pointmass) that an 8 N vehicle cannot follow: it lags 0.6 m and
    passes closer than its reference.  This term starts the turn from ``r_d`` on, in
    proportion to the approach speed; a reference moving along or away from the obstacle is
    not touched (the pair analogue is :func:`closing_damping_force`).
    """
    pos = np.ascontiguousarray(pos, dtype=float)
    out = np.zeros_like(pos)
    obst = np.ascontiguousarray(obstacles, dtype=float).reshape(-1, pos.shape[1])
    # gamma = 0: the (10.8) weight is exactly 0, only the damping is added
    _obstacle_forces(
        pos, np.ascontiguousarray(vel, dtype=float), obst, 0.0, 1.0, float(c), float(r_damping), out
    )
    return out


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
    X = np.ascontiguousarray(X, dtype=float)
    d = params.dim
    acc = np.empty((X.shape[0], d))
    des = np.ascontiguousarray(np.stack(desired), dtype=float)
    obst = np.ascontiguousarray(obstacles, dtype=float).reshape(-1, d)
    pref, plist = pair_list(X.shape[0], d)
    _acceleration(
        X,
        d,
        des,
        params.gains,
        params.packed,
        _beta_array(beta),
        _mask(pair_mask),
        obst,
        pref,
        plist,
        pair_scratch(X.shape[0]),
        acc,
    )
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
    out = np.empty_like(X, dtype=float)
    out[:, :d] = X[:, d:]
    out[:, d:] = team_acceleration(X, desired, params, beta, pair_mask, obstacles)
    return out


def team_rk4_step(
    X: np.ndarray,
    h: float,
    desired: np.ndarray,
    params: ReferenceParameters,
    betas: np.ndarray,
    pair_mask: np.ndarray,
    obstacles: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """One RK4 step of (10.5)-(10.6): ``(X[k+1], acceleration at t_k)``.

    ``desired`` is (3, 3, n, dim) (the desired triple at ``t``, ``t + h/2``, ``t + h``) and
    ``betas`` (3, 1, 1) or (3, n, n), C-contiguous float arrays; ``obstacles`` is (m, dim).
    """
    X_new = np.empty_like(X)
    acc = np.empty((X.shape[0], params.dim))
    rk4_kernel(X, h, desired, params.gains, params.packed, betas, pair_mask, obstacles, X_new, acc)
    return X_new, acc


def warm_up() -> None:
    """Compile (or load from the cache) every kernel of this module, with the argument types
    of a run, on a two-vehicle team."""
    X = np.array([[0.0, 0.0, 1.0, 0.0], [1.0, 0.5, 0.0, 0.0]])
    params = ReferenceParameters(np.ones(2), np.ones(2), accel_max=2.0, speed_max=3.0)
    mask = ~np.eye(2, dtype=bool)
    obst = np.array([[0.5, 0.0]])
    team_rk4_step(X, 0.01, np.zeros((3, 3, 2, 2)), params, np.full((3, 1, 1), 0.5), mask, obst)
    from refswarm.dynamics.trajectories import Line
    from refswarm.dynamics.trajectory_kernel import encode

    prog = encode([Line(np.zeros(2), np.ones(2))] * 2, 2)
    hist = np.zeros((3, 2, 4))
    hist[0] = X
    team_steps(
        hist,
        0,
        2,
        0.01,
        params.gains,
        params.packed,
        np.array([0.0, 0.0, 0.5, 0.5, 2.0, 0.0, 1.0]),
        np.ones((2, 2)),
        np.full((2, 2), 2.0),
        mask,
        obst,
        prog.nodes,
        prog.params,
        prog.roots,
        np.zeros((3, 1, 3, 2)),
        np.zeros((2, 2)),
        *pair_list(2, 2),
    )
    team_acceleration(X, (np.zeros((2, 2)),) * 3, params, np.ones((2, 2)), mask, obst)
    limit_acceleration(X[:, 2:], X[:, 2:], 2.0, None)
    collision_force(X[:, :2], -0.5, 0.5, 6.0, mask)
    closing_damping_force(X[:, :2], X[:, 2:], 1.0, 2.0, mask)
    obstacle_force(X[:, :2], obst, 8.0, 4.0)


__all__ = [
    "D_FLOOR",
    "ReferenceParameters",
    "closing_damping_force",
    "collision_force",
    "limit_acceleration",
    "obstacle_damping_force",
    "obstacle_force",
    "pair_list",
    "pair_potential_zero",
    "phi",
    "rk4_kernel",
    "team_acceleration",
    "team_rhs",
    "team_rk4_step",
    "team_steps",
    "warm_up",
]
