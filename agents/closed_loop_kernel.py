"""The Example 2.5.2 closed loop (rigid spacecraft + Theorem 2.3.1/2.4.1 compensator), compiled.

:func:`spacecraft_loop` advances ``z = [x (3), x_c]`` by ``n_steps`` classical RK4 steps of
size ``h`` exactly as :meth:`refswarm.agents.closed_loop.ClosedLoop.run` does with
:func:`refswarm.dynamics.integrate.rk4_step` (same stage combination), with the post-step
projection of ``u`` and the Theta_r check (§3.4-§3.5 of docs/ch02-saturation.md) after every
step.  The plant is ``dx = Ib^-1 (u - x x (Ib x))`` (``refswarm.dynamics.spacecraft``), the
regressor ``F = [x; x1^2, x2^2, x3^2, x1 x2, x2 x3, x3 x1]`` (s = 9) and the compensator is
the shared kernel :func:`refswarm.agents.control.compensator_kernel.compensator_core`.
``r_tab`` holds ``r_d`` on the half-step grid ``t = j h / 2`` (the times RK4 visits).
Returns 0, or 1 + the failing step index (Theta_r singular or a non-finite state).
"""

from __future__ import annotations

import math

import numpy as np

from refswarm.agents.control.compensator_kernel import (
    compensator_core,
    theta_r_ok,
    workspace_size,
)
from refswarm.dynamics import dormand_prince as dp
from refswarm.dynamics.compiled import kernel


@kernel
def _rhs(z, r_d, Ib, Ib_inv, cc, dims, u_max, du_max, out, ws):  # pragma: no cover - compiled
    x = z[:3]
    xc = z[3:]
    F = np.empty(9)
    J = np.zeros((9, 3))
    x1, x2, x3 = x[0], x[1], x[2]
    F[0], F[1], F[2] = x1, x2, x3
    F[3], F[4], F[5], F[6], F[7], F[8] = x1 * x1, x2 * x2, x3 * x3, x1 * x2, x2 * x3, x3 * x1
    J[0, 0] = 1.0
    J[1, 1] = 1.0
    J[2, 2] = 1.0
    J[3, 0] = 2 * x1
    J[4, 1] = 2 * x2
    J[5, 2] = 2 * x3
    J[6, 0], J[6, 1] = x2, x1
    J[7, 1], J[7, 2] = x3, x2
    J[8, 0], J[8, 2] = x3, x1
    dxc = np.empty(xc.shape[0])
    sig = np.empty(3 + 18)
    compensator_core(xc, x, F, J, r_d, cc, dims, u_max, du_max, dxc, sig, ws)
    out[3:] = dxc
    # plant: Ib^-1 (u - x x (Ib x)), u the compensator's state
    n = 3
    w = np.empty(3)
    for i in range(3):
        acc = 0.0
        for j in range(3):
            acc += Ib[i, j] * x[j]
        w[i] = acc
    g = np.empty(3)
    g[0] = x[1] * w[2] - x[2] * w[1]
    g[1] = x[2] * w[0] - x[0] * w[2]
    g[2] = x[0] * w[1] - x[1] * w[0]
    ou = n + n + 3
    for i in range(3):
        acc = 0.0
        for j in range(3):
            acc += Ib_inv[i, j] * (z[ou + j] - g[j])
        out[i] = acc


@kernel
def spacecraft_loop(
    z, h, n_steps, r_tab, Ib, Ib_inv, cc, dims, u_max, du_max, tol
):  # pragma: no cover
    """Advance ``z`` in place; see the module docstring."""
    nz = z.shape[0]
    k1 = np.empty(nz)
    k2 = np.empty(nz)
    k3 = np.empty(nz)
    k4 = np.empty(nz)
    zs = np.empty(nz)
    hh = 0.5 * h
    h6 = h / 6.0
    ou = 3 + 3 + 3
    oR = 3 + 3 + 6 + 3 * (9 + 3 + 3)
    T = np.empty((3, 3))
    ws = np.empty(workspace_size(3, 3, 9))
    for k in range(n_steps):
        _rhs(z, r_tab[2 * k], Ib, Ib_inv, cc, dims, u_max, du_max, k1, ws)
        for i in range(nz):
            zs[i] = z[i] + hh * k1[i]
        _rhs(zs, r_tab[2 * k + 1], Ib, Ib_inv, cc, dims, u_max, du_max, k2, ws)
        for i in range(nz):
            zs[i] = z[i] + hh * k2[i]
        _rhs(zs, r_tab[2 * k + 1], Ib, Ib_inv, cc, dims, u_max, du_max, k3, ws)
        for i in range(nz):
            zs[i] = z[i] + h * k3[i]
        _rhs(zs, r_tab[2 * k + 2], Ib, Ib_inv, cc, dims, u_max, du_max, k4, ws)
        for i in range(nz):
            z[i] = z[i] + h6 * (((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i])
            if not math.isfinite(z[i]):
                return 1 + k
        if math.isfinite(u_max):
            for i in range(3):
                z[ou + i] = min(max(z[ou + i], -u_max), u_max)
        for i in range(3):
            for j in range(3):
                T[i, j] = z[oR + i * 3 + j]
        if not theta_r_ok(T, tol):
            return 1 + k
    return 0


@kernel
def _projected_rhs(t, z, zp, r_d, Ib, Ib_inv, cc, dims, u_max, du_max, out, ws):  # pragma: no cover
    """``rhs(P(z))``: the loop's derivative with ``u`` clipped to ``|u_i| <= u_max``."""
    ou = 3 + 3 + 3
    for i in range(z.shape[0]):
        zp[i] = z[i]
    if math.isfinite(u_max):
        for i in range(3):
            zp[ou + i] = min(max(z[ou + i], -u_max), u_max)
    _rhs(zp, r_d, Ib, Ib_inv, cc, dims, u_max, du_max, out, ws)


@kernel
def spacecraft_adaptive(
    z, t_end, rtol, atol, r_d, Ib, Ib_inv, cc, dims, u_max, du_max, tol, counts
):  # pragma: no cover
    """Advance ``z`` in place from 0 to ``t_end`` with Dormand-Prince 5(4) and SciPy's error
    control (:mod:`refswarm.dynamics.dormand_prince`) on ``z -> rhs(P(z))``, ``P`` the
    amplitude clip of ``u`` (the form an adaptive solver without a post-step hook needs),
    then ``z <- P(z)``.  ``r_d`` is constant (Example 2.5.2 regulates to zero).
    ``counts`` receives [accepted steps, rejected steps, rhs evaluations].
    Returns 0, 1 + the step index where Theta_r became singular or the state non-finite,
    or -1 if the step fell below SciPy's minimum."""
    nz = z.shape[0]
    K = np.empty((7, nz))
    ys = np.empty(nz)
    y_new = np.empty(nz)
    zp = np.empty(nz)
    err = np.empty(nz)
    ws = np.empty(workspace_size(3, 3, 9))
    T = np.empty((3, 3))
    oR = 3 + 3 + 6 + 3 * (9 + 3 + 3)
    ou = 3 + 3 + 3
    nfev = 0
    t = 0.0
    f = np.empty(nz)
    _projected_rhs(t, z, zp, r_d, Ib, Ib_inv, cc, dims, u_max, du_max, f, ws)
    nfev += 1
    h0 = min(dp.first_guess(z, f, rtol, atol), t_end)
    for i in range(nz):
        ys[i] = z[i] + h0 * f[i]
    _projected_rhs(h0, ys, zp, r_d, Ib, Ib_inv, cc, dims, u_max, du_max, K[1], ws)
    nfev += 1
    h_abs = min(dp.initial_step(z, f, K[1], h0, rtol, atol), t_end)
    accepted = 0
    rejected = 0
    while t < t_end:
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        was_rejected = False
        while True:
            if h_abs < min_step:
                return -1
            t_new = t + h_abs
            if t_new > t_end:
                t_new = t_end
            h = t_new - t
            h_abs = abs(h)
            for i in range(nz):
                K[0, i] = f[i]
            for s in range(1, 6):
                for i in range(nz):
                    acc = 0.0
                    for j in range(s):
                        acc += K[j, i] * dp.A[s, j]
                    ys[i] = z[i] + acc * h
                _projected_rhs(t + dp.C[s] * h, ys, zp, r_d, Ib, Ib_inv, cc, dims, u_max,
                               du_max, K[s], ws)  # fmt: skip
            for i in range(nz):
                acc = 0.0
                for j in range(6):
                    acc += K[j, i] * dp.B[j]
                y_new[i] = z[i] + h * acc
            _projected_rhs(t + h, y_new, zp, r_d, Ib, Ib_inv, cc, dims, u_max, du_max, K[6], ws)
            nfev += 6
            for i in range(nz):
                acc = 0.0
                for j in range(7):
                    acc += K[j, i] * dp.E[j]
                err[i] = acc * h
            norm = dp.rms_scaled(err, z, y_new, rtol, atol)
            factor = dp.step_factor(norm, was_rejected)
            h_abs *= factor
            if norm < 1.0:
                break
            was_rejected = True
            rejected += 1
        t = t_new
        accepted += 1
        for i in range(nz):
            z[i] = y_new[i]
            f[i] = K[6, i]
            if not math.isfinite(z[i]):
                return 1 + accepted
        for i in range(3):
            for j in range(3):
                T[i, j] = min(max(z[oR + i * 3 + j], -1e300), 1e300)
        if not theta_r_ok(T, tol):
            return 1 + accepted
    if math.isfinite(u_max):
        for i in range(3):
            z[ou + i] = min(max(z[ou + i], -u_max), u_max)
    counts[0] = accepted
    counts[1] = rejected
    counts[2] = nfev
    return 0


def run_spacecraft_adaptive(
    setup, rtol: float = 1e-6, atol: float = 1e-9, horizon: float | None = None
) -> tuple[np.ndarray, dict]:
    """The final closed-loop state of an Example 2.5.2 setup by the compiled Dormand-Prince
    loop (:func:`spacecraft_adaptive`), and its step counts (``accepted``, ``rejected``,
    ``nfev``)."""
    from refswarm.agents.control.compensator_kernel import pack_constants

    ctrl = setup.controller
    if setup.desired.kind != "zero":
        raise ValueError("spacecraft_adaptive integrates regulation (a constant r_d) only")
    horizon = setup.horizon if horizon is None else horizon
    z = np.concatenate([np.asarray(setup.x0, float), ctrl.initial_state()])
    r_d = np.zeros(ctrl.m)
    cc, dims = pack_constants(ctrl)
    lim = ctrl.limits
    p = setup.plant
    counts = np.zeros(3, dtype=np.int64)
    status = spacecraft_adaptive(
        z, float(horizon), float(rtol), float(atol), r_d, np.ascontiguousarray(p.Ib),
        np.ascontiguousarray(p.Ib_inv), cc, dims, float(lim.u_max), float(lim.du_max),
        ctrl.singular_tol, counts,
    )  # fmt: skip
    if status:
        raise FloatingPointError(f"Example 2.5.2 adaptive loop failed ({status})")
    return z, {"accepted": int(counts[0]), "rejected": int(counts[1]), "nfev": int(counts[2])}


def run_spacecraft(setup, h: float, horizon: float | None = None) -> np.ndarray:
    """The final closed-loop state of an Example 2.5.2 setup (``ch2_setups.spacecraft``)."""
    from refswarm.agents.control.compensator_kernel import pack_constants

    ctrl = setup.controller
    horizon = setup.horizon if horizon is None else horizon
    n_steps = int(round(horizon / h))
    z = np.concatenate([np.asarray(setup.x0, float), ctrl.initial_state()])
    r_d = setup.reference_input()
    r_tab = np.ascontiguousarray([r_d(0.5 * h * j) for j in range(2 * n_steps + 1)], float)
    cc, dims = pack_constants(ctrl)
    lim = ctrl.limits
    p = setup.plant
    status = spacecraft_loop(
        z, h, n_steps, r_tab, np.ascontiguousarray(p.Ib), np.ascontiguousarray(p.Ib_inv), cc,
        dims, float(lim.u_max), float(lim.du_max), ctrl.singular_tol,
    )  # fmt: skip
    if status:
        raise FloatingPointError(f"Example 2.5.2 loop failed at step {status - 1}")
    return z


__all__ = ["run_spacecraft", "run_spacecraft_adaptive", "spacecraft_adaptive", "spacecraft_loop"]
