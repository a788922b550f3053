"""One reference tick of the ``auv`` vehicle kind, compiled: SQUID-2 + the Section 6.4 law.

:func:`auv_tick` is what :meth:`refswarm.agents.auv_kind.AuvMover.step` runs: ``substeps``
classical RK4 steps of ``z = [eta, nu (6), x_r (4), x_c (36)]`` for the plant (4.3), (5.4)
(:class:`refswarm.dynamics.marine.MarineVehicle`), the reference system (4.7) driven by the
held (6.53) input, and the Theorem 6.4.1 law (:mod:`refswarm.agents.control.marine_indirect`:
geometry (5.7)-(5.16), predictor (6.33)-(6.41), projection (6.49)-(6.51) per component, the
saturation through ``r_s`` of docs/ch05-06-marine.md §9.6), with the law's own command observed
at the reshaped input (``_ObservedLaw``).  Only the "exact" variant with the "component"
projection (the kind's law) is compiled.  The Python forms stay the general implementation
(reproductions of Chapters 5-6) and the test oracle of this kernel.

``lp = [a, g1, g2, g_nu, gamma1, gamma2, omega0, zeta, tau1_max, tau2_max, c_t, rho_i, rho_o,
reshape]`` (``reshape`` 1: recompute ``r_s`` by the exact inverse; 0: clip ``tau*`` only, the
saturation-unaware baseline, which a fault test uses),
``th = [Theta1* (30), Theta2v* (3)]`` (the true plant), ``held`` the six floats of x_d,
``out = [excess_max, tau1, tau2, status, violations, tau_tol]``: the largest excess of the
law's own command over ``tau_max`` (relative), the applied tau at the new state, the status (0
ok, 1 singular, 2 diverged), the count of substeps whose excess passed ``tau_tol``.
"""

from __future__ import annotations

import math

import numpy as np

from refswarm.agents.control.marine_common import DET_MIN, ED_MIN
from refswarm.dynamics.compiled import export, kernel


@kernel
def _law(x, xr, rs0, rs1, xc, lp, res):  # pragma: no cover - compiled
    """``IndirectAdaptive.control`` (exact, component projection): fills ``res[:40]`` with
    ``[tau1, tau2, rs1, rs2, dxc (36)]`` and ``res[40:42] = tau*``; returns 0 or 1 (singular)."""
    a, g1, g2, g_nu, gamma1, gamma2 = lp[0], lp[1], lp[2], lp[3], lp[4], lp[5]
    omega0, zeta, tmax1, tmax2, c_t, rho_i, rho_o = (
        lp[6], lp[7], lp[8], lp[9], lp[10], lp[11], lp[12],
    )  # fmt: skip
    px, py, psi, u, v, r = x[0], x[1], x[2], x[3], x[4], x[5]
    # geometry (5.7)-(5.16)
    dx, dy = xr[0] - px, xr[1] - py
    ed = math.hypot(dx, dy)
    if not ed > ED_MIN:
        return 1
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
    w2 = omega0**2
    z2 = 2.0 * zeta * omega0
    a1 = -w2 * xr[0] - z2 * xr21 + w2 * rs0 + r * xr22
    a2 = -w2 * xr[1] - z2 * xr22 + w2 * rs1 - r * xr21
    gg1 = -g1 * ed * jg1
    gg2 = -g1 * ed * jg2
    f1 = cp * a1 + sp * a2
    f2 = -sp * a1 + cp * a2
    q2d1, q2d2 = gg1, gg2
    ph = np.empty(10)
    ph[0], ph[1], ph[2] = u, v, r
    ph[3], ph[4], ph[5] = abs(u) * u, abs(v) * v, abs(r) * r
    ph[6], ph[7], ph[8], ph[9] = u * v, u * r, v * r, r * r
    ev0, ev1, ev2 = u - xc[0], v - xc[1], r - xc[2]
    p0h1 = q1 + ev0 - ed * sb * ev2
    p0h2 = q2 + ev1 + ed * cb * ev2
    e2h1, e2h2 = p0h1 - q2d1, p0h2 - q2d2
    up0 = -jg1 + g_nu * ev0
    up1 = -jg2 + g_nu * ev1
    up2 = ed * sb * jg1 - ed * cb * jg2 + g_nu * ev2
    t1p = np.empty(3)
    for i in range(3):
        acc = 0.0
        for j in range(10):
            acc += xc[3 + 10 * i + j] * ph[j]
        t1p[i] = acc
    h0, h1, h2 = t1p[0] + up0, t1p[1] + up1, t1p[2] + up2
    beh1 = -h0 + ed * sb * h2
    beh2 = -h1 - ed * cb * h2
    rh = xc[2]
    rsp1, rsp2 = rh * q2, -rh * q1
    # phi2 (5.14) along q
    zz1 = cb * q1 + sb * q2
    zz2 = -sb * q1 + cb * q2
    n1 = (ed + ga1) * zz1
    n2 = ga2 * zz1 + (0.5 * cb + ga1) * zz2
    p21, p22 = g1 * (cb * n1 - sb * n2), g1 * (sb * n1 + cb * n2)
    rest1 = -beh1 - p21 - rsp1 - jg1 - g2 * e2h1
    rest2 = -beh2 - p22 - rsp2 - jg2 - g2 * e2h2
    t21, t22, t23 = xc[33], xc[34], xc[35]
    b11, b12, b21, b22 = -t21, ed * sb * t23, 0.0, -t22 - ed * cb * t23
    det = b11 * b22 - b12 * b21
    if not abs(det) > DET_MIN:
        return 1
    i11, i12, i21, i22 = b22 / det, -b12 / det, -b21 / det, b11 / det
    ts1 = i11 * (rest1 - f1) + i12 * (rest2 - f2)
    ts2 = i21 * (rest1 - f1) + i22 * (rest2 - f2)
    tau1, tau2, rs1o, rs2o = ts1, ts2, rs0, rs1
    if not (abs(ts1) <= tmax1 and abs(ts2) <= tmax2):  # saturate (docs/ch05-06-marine.md §9.6)
        s1 = min(max(ts1, -tmax1), tmax1)
        s2 = min(max(ts2, -tmax2), tmax2)
        dt = i11 * i22 - i12 * i21
        if dt == 0.0:
            return 1
        ai11, ai12, ai21, ai22 = i22 / dt, -i12 / dt, -i21 / dt, i11 / dt
        c = -(1.0 / omega0**2)
        k11 = c * (cp * ai11 + (-sp) * ai21)
        k12 = c * (cp * ai12 + (-sp) * ai22)
        k21 = c * (sp * ai11 + cp * ai21)
        k22 = c * (sp * ai12 + cp * ai22)
        d1, d2 = s1 - ts1, s2 - ts2
        if (d1 != 0.0 or d2 != 0.0) and lp[13] != 0.0:
            rs1o = rs0 + (k11 * d1 + k12 * d2)
            rs2o = rs1 + (k21 * d1 + k22 * d2)
        tau1, tau2 = s1, s2
    res[0], res[1], res[2], res[3] = tau1, tau2, rs1o, rs2o
    res[40], res[41] = ts1, ts2
    res[4] = t1p[0] + t21 * tau1 + up0
    res[5] = t1p[1] + t22 * tau2 + up1
    res[6] = t1p[2] + t23 * tau2 + up2
    ev = (ev0, ev1, ev2)
    for i in range(3):
        for j in range(10):
            res[7 + 10 * i + j] = ev[i] * (gamma1 * ph[j])
    zeta_ = (gamma2 * tau1 * ev0, gamma2 * tau2 * ev1, gamma2 * tau2 * ev2)
    ri2, ro2 = rho_i**2, rho_o**2
    for i in range(3):
        ti = xc[33 + i]
        zi = zeta_[i]
        f = ((ti - c_t) ** 2 - ri2) / (ro2 - ri2)
        fp = 2.0 * (ti - c_t) / (ro2 - ri2)
        res[37 + i] = zi * (1.0 - f) if (f >= 0.0 and fp * zi > 0.0) else zi
    return 0


@kernel
def _rhs(z, held, lp, th, out, res, ex):  # pragma: no cover - compiled
    """``MarineLoop.rhs`` with ``_ObservedLaw``; ``ex[0]`` keeps the largest excess."""
    omega0, zeta, tmax1, tmax2 = lp[6], lp[7], lp[8], lp[9]
    w2 = omega0**2
    z2 = 2.0 * zeta * omega0
    rsd0 = (held[4] + z2 * held[2] + w2 * held[0]) / w2
    rsd1 = (held[5] + z2 * held[3] + w2 * held[1]) / w2
    x = z[0:6]
    xr = z[6:10]
    xc = z[10:]
    if _law(x, xr, rsd0, rsd1, xc, lp, res) != 0:
        return 1
    tau1, tau2, rs1, rs2 = res[0], res[1], res[2], res[3]
    o1, o2 = tau1, tau2
    if abs(tau1) >= tmax1 or abs(tau2) >= tmax2:  # the clip acted: the law's own command
        own = np.empty(42)
        if _law(x, xr, rs1, rs2, xc, lp, own) != 0:
            return 1
        o1, o2 = own[40], own[41]
    e = max(abs(o1) / tmax1, abs(o2) / tmax2) - 1.0
    if e > ex[0]:
        ex[0] = e
    psi, u, v, r = x[2], x[3], x[4], x[5]
    c, s = math.cos(psi), math.sin(psi)
    ph = (u, v, r, abs(u) * u, abs(v) * v, abs(r) * r, u * v, u * r, v * r, r * r)
    nd = np.empty(3)
    for i in range(3):
        acc = 0.0
        for j in range(10):
            acc += th[10 * i + j] * ph[j]
        nd[i] = acc
    out[0] = c * u - s * v
    out[1] = s * u + c * v
    out[2] = r
    out[3] = nd[0] + th[30] * tau1
    out[4] = nd[1] + th[31] * tau2
    out[5] = nd[2] + th[32] * tau2
    out[6] = xr[2]
    out[7] = xr[3]
    out[8] = -w2 * xr[0] - z2 * xr[2] + w2 * rs1
    out[9] = -w2 * xr[1] - z2 * xr[3] + w2 * rs2
    out[10:] = res[4:40]
    return 0


_SIGNATURE = "void(f8[::1], f8[::1], f8[::1], f8[::1], f8, i8, f8[::1])"


@export("auv_tick", _SIGNATURE)
@kernel
def auv_tick(z, held, lp, th, h, substeps, out):  # pragma: no cover - compiled
    """Advance ``z`` in place by one tick; see the module docstring."""
    nz = z.shape[0]
    k1 = np.empty(nz)
    k2 = np.empty(nz)
    k3 = np.empty(nz)
    k4 = np.empty(nz)
    zs = np.empty(nz)
    zn = np.empty(nz)
    res = np.empty(42)
    ex = np.empty(1)
    hh = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        ex[0] = -1.0
        if _rhs(z, held, lp, th, k1, res, ex) != 0:
            out[3] = 1.0
            return
        for i in range(nz):
            zs[i] = z[i] + hh * k1[i]
        if _rhs(zs, held, lp, th, k2, res, ex) != 0:
            out[3] = 1.0
            return
        for i in range(nz):
            zs[i] = z[i] + hh * k2[i]
        if _rhs(zs, held, lp, th, k3, res, ex) != 0:
            out[3] = 1.0
            return
        for i in range(nz):
            zs[i] = z[i] + h * k3[i]
        if _rhs(zs, held, lp, th, k4, res, ex) != 0:
            out[3] = 1.0
            return
        for i in range(nz):
            zn[i] = z[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            if not math.isfinite(zn[i]):
                out[3] = 2.0
                return
        z[:] = zn
        out[0] = max(out[0], ex[0])
        out[4] += 1.0 if ex[0] > out[5] else 0.0
    # the applied tau at the new state (what AuvMover.control() reports)
    ex[0] = -1.0
    if _rhs(z, held, lp, th, k1, res, ex) == 0:
        out[1], out[2] = res[0], res[1]
    else:
        out[1], out[2] = math.nan, math.nan


def warm_up() -> None:
    """Compile (or load from the cache) once: one tick of a default vehicle."""
    import refswarm.agents.auv_kind  # noqa: F401 - registers the "auv" kind
    from refswarm.agents.vehicle_kinds import Setpoint, make_mover

    sp = Setpoint(np.zeros(2), np.array([1.0, 0.0]), np.zeros(2), np.zeros(2))
    make_mover("auv", 2, np.zeros(2), np.array([1.0, 0.0]), {}).step(sp, 0.01, sp)


__all__ = ["auv_tick", "warm_up"]
