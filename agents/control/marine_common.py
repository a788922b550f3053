"""Shared maths of the Chapter 5-6 tracking laws: errors, virtual velocity, saturation.

All laws steer the tracking errors ``e1 = [e_d, beta]`` (5.7)-(5.8) to ``(a, 0)``: the
reference point ``x_r1`` is held at distance ``a`` dead ahead of the centre of gravity.
``beta`` uses the standard ``atan2(dy, dx)`` (AMB-5: the printed argument order is swapped).

Quantities (docs/ch05-06-marine.md §4), computed in plain floats on the hot path:

- ``gamma = [sin^2(beta/2) + e_d - a, sin(beta)/2]`` and ``J_s(beta) gamma`` (5.12)-(5.13);
- ``q2_des = -g1 e_d J_s(beta) gamma`` (5.13);
- the true virtual velocity ``q2 = phi0(nu) = J_s^T(psi) x_r2 + B_e(e1) nu`` (5.11), (AMB-16);
- ``phi2 = -dq2_des/dt = g1 J_s(beta)(K + [gamma S^T gamma]) J_s^T(beta) q2`` (5.14) with the
  leading minus sign restored (AMB-6);
- ``F = J_s^T(psi)(dx_r2/dt + r S x_r2)`` (docs/ch05-06-marine.md §4.4) with the reference (4.7).

Amplitude saturation (docs/ch05-06-marine.md §9.6, the Chapter-2 method for a static law): every law here is
``tau = tau_0 - A F`` and F is affine in the reference input ``r_s`` through
``J_s^T(psi) omega0^2 r_s``; the clipped command is produced exactly by the reference input
``r_s = r_sd + K_s^{-1}(sat(tau*) - tau*)`` with ``K_s^{-1} = -omega0^{-2} J_s(psi) A^{-1}``
(:func:`refswarm.agents.control.saturation.reshape_reference`), and the same modified ``r_s`` drives the
reference model and every other use of F, so the error identities ((6.44) for 6.4) stay exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from refswarm.agents.control.saturation import clip_amplitude, reshape_reference
from refswarm.dynamics.integrate import SimulationDiverged

#: |det(B_e Theta2)| below this aborts the run (DECIDE-4).
DET_MIN = 1e-12
#: e_d below this aborts the run: beta and Q1 are undefined at e_d = 0 (DECIDE-4).
ED_MIN = 1e-6


@dataclass(frozen=True)
class ReferenceParams:
    """The reference system (4.7)-(4.8) with scalar ``omega0``, ``zeta`` (every example)."""

    omega0: float
    zeta: float

    def __post_init__(self) -> None:
        if not (self.omega0 > 0.0 and self.zeta > 0.0):
            raise ValueError("reference omega0 and zeta must be positive")


@dataclass
class Geometry:
    """Everything a law needs from ``(eta, nu, x_r, r_s)`` at one instant (floats)."""

    ed: float
    beta: float
    cb: float
    sb: float
    g1: float  # gamma components
    g2: float
    jg1: float  # J_s(beta) gamma
    jg2: float
    q2d1: float  # q2_des
    q2d2: float
    q1: float  # true q2 = phi0(nu)
    q2: float
    cp: float  # cos psi, sin psi
    sp: float
    f1: float  # F
    f2: float
    rs1: float  # r_s used in F
    rs2: float


def geometry(
    x: float,
    y: float,
    psi: float,
    u: float,
    v: float,
    r: float,
    xr: list[float],
    rs: tuple[float, float],
    ref: ReferenceParams,
    a: float,
    g1: float,
    t: float = 0.0,
) -> Geometry:
    """Evaluate the tracking errors (5.7)-(5.8) and the terms of (5.11)-(5.16)."""
    dx, dy = xr[0] - x, xr[1] - y
    ed = math.hypot(dx, dy)
    if not ed > ED_MIN:
        raise SimulationDiverged(t, f"e_d = {ed:.3g} (singular tracking error)")
    beta = math.atan2(dy, dx) - psi
    cb, sb = math.cos(beta), math.sin(beta)
    ga1 = 0.5 * (1.0 - cb) + ed - a
    ga2 = 0.5 * sb
    jg1 = cb * ga1 - sb * ga2
    jg2 = sb * ga1 + cb * ga2
    cp, sp = math.cos(psi), math.sin(psi)
    xr21, xr22 = xr[2], xr[3]
    q1 = cp * xr21 + sp * xr22 - u + ed * sb * r
    q2 = -sp * xr21 + cp * xr22 - v - ed * cb * r
    w2 = ref.omega0**2
    z2 = 2.0 * ref.zeta * ref.omega0
    a1 = -w2 * xr[0] - z2 * xr21 + w2 * rs[0] + r * xr22
    a2 = -w2 * xr[1] - z2 * xr22 + w2 * rs[1] - r * xr21
    return Geometry(
        ed,
        beta,
        cb,
        sb,
        ga1,
        ga2,
        jg1,
        jg2,
        -g1 * ed * jg1,
        -g1 * ed * jg2,
        q1,
        q2,
        cp,
        sp,
        cp * a1 + sp * a2,
        -sp * a1 + cp * a2,
        rs[0],
        rs[1],
    )


def phi2(gm: Geometry, g1: float, p1: float, p2: float) -> tuple[float, float]:
    """``-dq2_des/dt`` of (5.14) (sign restored, AMB-6) along the velocity ``[p1, p2]``.

    ``K + [gamma S^T gamma] = [[e_d + gamma1, 0], [gamma2, cos(beta)/2 + gamma1]]`` since
    ``gamma2 = sin(beta)/2``.
    """
    cb, sb = gm.cb, gm.sb
    z1 = cb * p1 + sb * p2
    z2 = -sb * p1 + cb * p2
    n1 = (gm.ed + gm.g1) * z1
    n2 = gm.g2 * z1 + (0.5 * cb + gm.g1) * z2
    return g1 * (cb * n1 - sb * n2), g1 * (sb * n1 + cb * n2)


def saturate(
    tau: tuple[float, float],
    a_mat,
    gm: Geometry,
    ref: ReferenceParams,
    limits: tuple[float, float] | None,
) -> tuple[float, float, float, float, float, float, bool]:
    """Clip ``tau*`` and return ``(tau1, tau2, rs1, rs2, dF1, dF2, saturated)`` (docs/ch05-06-marine.md §9.6).

    ``a_mat`` is ``A`` of ``tau = tau_0 - A F`` as ``(a11, a12, a21, a22)`` (or a 2x2 array);
    ``dF`` is the change of F caused by the modified reference input, which the caller adds to
    F wherever it uses it.  Unsaturated calls return at once (no arrays are built).
    """
    if limits is None or (abs(tau[0]) <= limits[0] and abs(tau[1]) <= limits[1]):
        return tau[0], tau[1], gm.rs1, gm.rs2, 0.0, 0.0, False
    t_star = np.array(tau)
    t_sat = np.array(
        [clip_amplitude(t_star[:1], limits[0])[0], clip_amplitude(t_star[1:], limits[1])[0]]
    )
    try:
        a_inv = np.linalg.inv(np.asarray(a_mat, dtype=float).reshape(2, 2))
    except np.linalg.LinAlgError:
        raise SimulationDiverged(0.0, "saturation: singular input map") from None
    js_psi = np.array([[gm.cp, -gm.sp], [gm.sp, gm.cp]])
    k_inv = -(1.0 / ref.omega0**2) * (js_psi @ a_inv)
    rs = reshape_reference(np.array([gm.rs1, gm.rs2]), t_star, t_sat, k_inv)
    d_f = -(a_inv @ (t_sat - t_star))
    return (
        float(t_sat[0]),
        float(t_sat[1]),
        float(rs[0]),
        float(rs[1]),
        float(d_f[0]),
        float(d_f[1]),
        True,
    )


def inv2(a11: float, a12: float, a21: float, a22: float, t: float = 0.0) -> tuple:
    """Inverse of a 2x2 matrix as four floats; raises when ``|det| < DET_MIN`` (DECIDE-4)."""
    det = a11 * a22 - a12 * a21
    if not abs(det) > DET_MIN:
        raise SimulationDiverged(t, f"decoupling matrix singular (det = {det:.3g})")
    return a22 / det, -a12 / det, -a21 / det, a11 / det
