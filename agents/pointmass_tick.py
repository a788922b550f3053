"""One reference tick of the ``pointmass`` vehicle kind, compiled (plant + compensator + observer).

:func:`pointmass_tick` is what :meth:`refswarm.agents.vehicle_kinds.PointMassMover.step` runs:
the re-anchoring of the controller frame, the exact-inversion reference input (spec ch2 §3.6,
docs/ch02-saturation.md §3.6), ``substeps`` classical RK4 steps of the closed loop
``z = [x (plant), x_c (compensator), (filter), (observer)]`` with the point-mass plant
(``refswarm.dynamics.pointmass``), its regressor ``F = [p, v, |v| v / V_SCALE]``, the Theorem
2.4.1 compensator (:func:`refswarm.agents.control.compensator_kernel.compensator_core`) and,
for position-only vehicles, the Section 7.5 smoothing filter and the Theorem 7.3.1 observer
(:func:`refswarm.agents.control.observers.double_integrator.observer_rates`); then the
post-step amplitude projection (§3.4), the Theta_r check (§3.5, flag F21) and the count of
limit violations observed on the compensator's own command before the projection.

The RK4 combination is written as the numpy form wrote it (``z + (h/2) k1``,
``z + (h/6) (((k1 + 2 k2) + 2 k3) + k4)``).  The numpy step this replaced is the test oracle
(``tests/agents/pointmass_oracle.py``).

Layout ``lay = [dim, n_ctrl (end of x_c in z), n_filt, position_only, substeps]``; ``fp = [h,
anchor_radius, u_max, du_max, mass, c1, c2, filter wn, filter zeta, singular_tol, u_max of
sigma*]`` (the last equals ``u_max``: it is the bound the compensator imposes, the third the
one the post-step projection imposes; a fault test breaks the first alone);
``inv = [A_r' (n x n), (B_r^+)' (n x d), T_r' (d x d)]``; ``stats = [violations, clamp_max,
reanchors, status]`` (status 0 ok, 1 Theta_r singular, 2 diverged), updated in place.
"""

from __future__ import annotations

import math

import numpy as np

from refswarm.agents.control.compensator_kernel import (
    compensator_core,
    theta_r_ok,
    workspace_size,
)
from refswarm.agents.control.observers.double_integrator import observer_rates
from refswarm.dynamics.compiled import export, kernel
from refswarm.dynamics.pointmass import V_SCALE

STATUS_OK, STATUS_SINGULAR, STATUS_DIVERGED = 0, 1, 2


@kernel
def _rhs(z, anchor, y, r_d, cc, dims, oc, lay, fp, out, ws):  # pragma: no cover - compiled
    d = lay[0]
    n = 2 * d
    nc = lay[1]
    nf = lay[2]
    po = lay[3]
    u_max, du_max, mass, c1, c2 = fp[10], fp[3], fp[4], fp[5], fp[6]
    # controller's view of the state
    x = np.empty(n)
    if po == 0:
        for i in range(d):
            x[i] = z[i] - anchor[i]
            x[d + i] = z[d + i]
    else:
        yo = y
        if nf > 0:
            wn, zeta = fp[7], fp[8]
            w2 = wn**2
            zw = 2.0 * zeta * wn
            for i in range(d):
                out[nc + i] = z[nc + d + i]
                out[nc + d + i] = w2 * (y[i] - z[nc + i]) - zw * z[nc + d + i]
            yo = z[nc : nc + d].copy()
        s = z[nc + nf :]
        ds = np.empty(s.shape[0])
        observer_rates(s, yo, oc, ds)
        out[nc + nf :] = ds
        for i in range(d):
            x[i] = y[i] - anchor[i]
            x[d + i] = s[d + i]
    # regressor and Jacobian at the controller's state
    F = np.empty(3 * d)
    J = np.zeros((3 * d, n))
    for i in range(d):
        vi = x[d + i]
        F[i] = x[i]
        F[d + i] = vi
        F[2 * d + i] = abs(vi) * vi * (1.0 / V_SCALE)
        J[i, i] = 1.0
        J[d + i, d + i] = 1.0
        J[2 * d + i, d + i] = 2.0 * abs(vi) / V_SCALE
    # plant (true parameters), driven by the compensator's state u
    ou = n + n + d
    for i in range(d):
        v = z[d + i]
        out[i] = v
        out[d + i] = ((z[ou + i] - c1 * v) - c2 * abs(v) * v) / mass
    xc = z[n:nc]
    dxc = np.empty(nc - n)
    sig = np.empty(n + 6 * d)
    compensator_core(xc, x, F, J, r_d, cc, dims, u_max, du_max, dxc, sig, ws)
    out[n:nc] = dxc


_SIGNATURE = (
    "void(f8[::1], f8[::1], f8[::1], f8[:, ::1], f8[::1], i8[::1], f8[::1], f8[::1], i8[::1],"
    " f8[::1], f8[::1], f8[::1])"
)


@export("pointmass_tick", _SIGNATURE)
@kernel
def pointmass_tick(z, anchor, y, sp, cc, dims, oc, inv, lay, fp, stats, u_out):  # pragma: no cover
    """One tick from the setpoint rows ``sp = [p, v, a, j]``; see the module docstring.

    ``z`` and ``anchor`` are updated in place unless ``stats[3]`` reports a failure (then ``z``
    is left at the start of the failing substep); ``u_out`` receives the last command before
    the projection.
    """
    d = lay[0]
    n = 2 * d
    nc = lay[1]
    po = lay[3]
    substeps = lay[4]
    h, radius, u_max, du_max = fp[0], fp[1], fp[2], fp[3]
    tol = fp[9]
    nz = z.shape[0]
    # re-anchor the controller frame (PointMassMover._reanchor)
    big = 0.0
    for i in range(d):
        sensed = y[i] if po != 0 else z[i]
        big = max(big, abs(sensed - anchor[i]))
    if big > radius:
        for i in range(d):
            sensed = y[i] if po != 0 else z[i]
            delta = sensed - anchor[i]
            anchor[i] = anchor[i] + delta
            z[n + i] -= delta
            z[n + n + i] -= delta
        stats[2] += 1.0
    # exact inversion: x_d = [p - anchor, v], dx_d = [v, a], ddx_d = [a, j]
    xd = np.empty(n)
    dxd = np.empty(n)
    ddxd = np.empty(n)
    for i in range(d):
        xd[i] = sp[0, i] - anchor[i]
        xd[d + i] = sp[1, i]
        dxd[i] = sp[1, i]
        dxd[d + i] = sp[2, i]
        ddxd[i] = sp[2, i]
        ddxd[d + i] = sp[3, i]
    oAT, oBT, oTT = 0, n * n, n * n + n * d
    a1 = np.empty(n)
    a2 = np.empty(n)
    for j in range(n):
        s1 = 0.0
        s2 = 0.0
        for k in range(n):
            s1 += xd[k] * inv[oAT + k * n + j]
            s2 += dxd[k] * inv[oAT + k * n + j]
        a1[j] = dxd[j] - s1
        a2[j] = ddxd[j] - s2
    xr2d = np.empty(d)
    dxr2d = np.empty(d)
    for j in range(d):
        s1 = 0.0
        s2 = 0.0
        for k in range(n):
            s1 += a1[k] * inv[oBT + k * d + j]
            s2 += a2[k] * inv[oBT + k * d + j]
        xr2d[j] = s1
        dxr2d[j] = s2
    r_d = np.empty(d)
    for j in range(d):
        acc = 0.0
        for k in range(d):
            acc += dxr2d[k] * inv[oTT + k * d + j]
        r_d[j] = xr2d[j] + acc
    ou = n + n + d
    oR = n + n + 2 * d + d * (3 * d + d + n)
    k1 = np.empty(nz)
    k2 = np.empty(nz)
    k3 = np.empty(nz)
    k4 = np.empty(nz)
    zs = np.empty(nz)
    zn = np.empty(nz)
    hh = 0.5 * h
    h6 = h / 6.0
    rate_box = du_max * h * (1 + 1e-9) + 1e-12
    bound = 0.5 * h * du_max * (1 + 1e-9) + 1e-12
    T = np.empty((d, d))
    ws = np.empty(workspace_size(n, d, 3 * d))
    for _ in range(substeps):
        _rhs(z, anchor, y, r_d, cc, dims, oc, lay, fp, k1, ws)
        for i in range(nz):
            zs[i] = z[i] + hh * k1[i]
        _rhs(zs, anchor, y, r_d, cc, dims, oc, lay, fp, k2, ws)
        for i in range(nz):
            zs[i] = z[i] + hh * k2[i]
        _rhs(zs, anchor, y, r_d, cc, dims, oc, lay, fp, k3, ws)
        for i in range(nz):
            zs[i] = z[i] + h * k3[i]
        _rhs(zs, anchor, y, r_d, cc, dims, oc, lay, fp, k4, ws)
        finite = True
        for i in range(nz):
            zn[i] = z[i] + h6 * (((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i])
            if not math.isfinite(zn[i]):
                finite = False
        move = 0.0
        jump = False
        for i in range(d):
            own = zn[ou + i]
            u_out[i] = own
            if math.isfinite(u_max):
                zn[ou + i] = min(max(own, -u_max), u_max)
            move = max(move, abs(own - zn[ou + i]))
            if abs(own - z[ou + i]) > rate_box:
                jump = True
        for i in range(d):
            for j in range(d):
                T[i, j] = zn[oR + i * d + j]
        if not theta_r_ok(T, tol):
            stats[3] = 1.0
            return
        if not finite:
            stats[3] = 2.0
            return
        z[:] = zn
        stats[1] = max(stats[1], move)
        if move > bound or jump:
            stats[0] += 1.0
    _ = nc


def warm_up() -> None:
    """Compile (or load from the cache) once: a full-state and a position-only tick."""
    from refswarm.agents.vehicle_kinds import Setpoint, make_mover

    sp = Setpoint(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))
    for opts in ({}, {"position_only": 1, "position_filter_wn": 10.0}):
        make_mover("pointmass", 2, np.zeros(2), np.zeros(2), opts).step(sp, 0.01, sp)


__all__ = ["STATUS_DIVERGED", "STATUS_OK", "STATUS_SINGULAR", "pointmass_tick", "warm_up"]
