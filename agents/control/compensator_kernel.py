"""The compiled right-hand side of the Theorem 2.3.1 / 2.4.1 compensator (§3.3 of
docs/ch02-saturation.md), one numba kernel for every caller.

:func:`compensator_core` is the whole of §3.3 at one point: errors and regressors (2.10), the
closed-form ``u_d`` and its derivative (2.35)-(2.38), the rate (2.41) in its affine form
``H(S, r) = c + M r`` (2.67)-(2.68) (sign correction F4, Lyapunov weight ½ on Theta2, F5), the
limiting factors sigma* of (2.70)-(2.72), the exact inverse (2.73) and the update laws
(2.42)-(2.45).  The regressor ``F(x)`` and its Jacobian ``F'(x)`` are inputs (arrays), so the
same kernel serves the Chapter 2 reproductions (their plants' regressors evaluated in Python)
and the point-mass vehicle's fused tick (:mod:`refswarm.agents.pointmass_tick`).

Determinism (``docs/determinism.md``): plain loops, sums in index order, no BLAS, no
``fastmath``; the small linear solve of (2.73) is Gaussian elimination with partial pivoting in
a fixed order.  The numpy form this replaced is the test oracle
(``tests/agents/control/compensator_oracle.py``).

Packed constants (:func:`pack_constants`, row-major): ``P (n,n), N (m+n,n), [A_r B_r] (n,n+m),
T_r^-1 (m,m), Gamma1 (q,q), Gamma_r (m,m), Gamma2 (s+m,s+m), Gamma3' (n,n), K_u (m,m),
Lambda (m,m)`` with ``q = s+m+n``; ``dims = [n, m, s, variant (0=V0, 1=V1, 2=V2),
Lambda is I]``.  Outputs ``out = [e (n), e_u, u_d, r, du_star, du, sigma (m each)]``.
"""

from __future__ import annotations

import math

import numpy as np

from refswarm.dynamics.compiled import export, kernel

VARIANT_CODES = {"V0": 0, "V1": 1, "V2": 2}


def pack_constants(ctrl) -> tuple[np.ndarray, np.ndarray]:
    """``(c, dims)`` of an :class:`~refswarm.agents.control.compensator.AdaptiveCompensator`."""
    parts = [
        ctrl._P,
        ctrl._N,
        ctrl._ArBr,
        ctrl._Tr_inv,
        ctrl._G1,
        ctrl._Gr,
        ctrl._G2,
        ctrl._G3T,
        ctrl._Ku,
        ctrl._Lam,
    ]
    c = np.ascontiguousarray(np.concatenate([np.asarray(p, float).ravel() for p in parts]))
    dims = np.array(
        [ctrl.n, ctrl.m, ctrl.s, VARIANT_CODES[ctrl.variant], int(ctrl._Lam_is_identity)],
        dtype=np.int64,
    )
    return c, dims


@kernel
def _solve_small(A, b, x, scratch, m):  # pragma: no cover - compiled
    """``x = A^{-1} b`` for a small dense ``A`` (m x m, row-major flat): Gaussian elimination
    with partial pivoting, in ``scratch`` (m * m + m floats)."""
    M = scratch[: m * m]
    y = scratch[m * m : m * m + m]
    M[:] = A[: m * m]
    y[:] = b
    for k in range(m):
        piv = k
        best = abs(M[k * m + k])
        for i in range(k + 1, m):
            if abs(M[i * m + k]) > best:
                best = abs(M[i * m + k])
                piv = i
        if piv != k:
            for j in range(m):
                t = M[k * m + j]
                M[k * m + j] = M[piv * m + j]
                M[piv * m + j] = t
            t = y[k]
            y[k] = y[piv]
            y[piv] = t
        for i in range(k + 1, m):
            f = M[i * m + k] / M[k * m + k]
            for j in range(k, m):
                M[i * m + j] -= f * M[k * m + j]
            y[i] -= f * y[k]
    for i in range(m - 1, -1, -1):
        acc = y[i]
        for j in range(i + 1, m):
            acc -= M[i * m + j] * x[j]
        x[i] = acc / M[i * m + i]


@kernel
def workspace_size(n, m, s):  # pragma: no cover - compiled
    """Scratch floats :func:`compensator_core` needs (generous: every optional block)."""
    q, k2 = s + m + n, s + m
    return 8 * n + 20 * m + 2 * (m + n) + 2 * q + 2 * k2 + 2 * m * n + 3 * m * m + 16


@kernel
def _mv(c, off, rows, cols, v, out):  # pragma: no cover - compiled
    """``out = A v`` for the row-major ``rows x cols`` matrix ``A`` stored at ``c[off:]``."""
    for i in range(rows):
        acc = 0.0
        for j in range(cols):
            acc += c[off + i * cols + j] * v[j]
        out[i] = acc


@kernel
def compensator_core(xc, x, F, J, r_d, c, dims, u_max, du_max, dxc, out, ws):  # pragma: no cover
    """``dxc`` and the algebraic outputs of §3.3 at ``(xc, x, r_d)``; see the module docstring.

    ``ws`` is scratch space of at least :func:`workspace_size` floats (no allocation per call).
    """
    n, m, s, variant, lam_id = dims[0], dims[1], dims[2], dims[3], dims[4]
    q = s + m + n
    pos = 0
    k2 = s + m
    # offsets of the constants
    oP = 0
    oN = oP + n * n
    oAB = oN + (m + n) * n
    oTi = oAB + n * (n + m)
    oG1 = oTi + m * m
    oGr = oG1 + q * q
    oG2 = oGr + m * m
    oG3 = oG2 + k2 * k2
    oKu = oG3 + n * n
    oLam = oKu + m * m
    # offsets of the state
    o2 = n
    ou = n + m
    o1 = n + 2 * m
    oR = o1 + m * q
    oT2 = oR + m * m
    oT3 = oT2 + n * k2
    xr2 = xc[o2 : o2 + m]
    u = xc[ou : ou + m]
    e = ws[pos : pos + n]
    pos += n
    for i in range(n):
        e[i] = x[i] - xc[i]
    p = ws[pos : pos + n]
    pos += n
    _mv(c, oP, n, n, e, p)
    Ne = ws[pos : pos + m + n]
    pos += m + n
    _mv(c, oN, m + n, n, e, Ne)
    phi1 = ws[pos : pos + q]
    pos += q
    phi1[:s] = F
    phi1[s:] = Ne
    G1phi1 = ws[pos : pos + q]
    pos += q
    _mv(c, oG1, q, q, phi1, G1phi1)
    Grxr2 = ws[pos : pos + m]
    pos += m
    _mv(c, oGr, m, m, xr2, Grxr2)
    a_r = 0.0
    for i in range(m):
        a_r += xr2[i] * Grxr2[i]
    dxr1 = ws[pos : pos + n]
    pos += n
    _mv(c, oAB, n, n + m, xc[: n + m], dxr1)
    Tinv_xr2 = ws[pos : pos + m]
    pos += m
    _mv(c, oTi, m, m, xr2, Tinv_xr2)
    pg = 0.0
    for j in range(q):
        pg += phi1[j] * G1phi1[j]
    Ndxr1 = ws[pos : pos + m + n]
    pos += m + n
    _mv(c, oN, m + n, n, dxr1, Ndxr1)
    ud = ws[pos : pos + m]
    pos += m
    h = ws[pos : pos + m * n]
    pos += m * n
    inner = ws[pos : pos + m]
    pos += m
    for i in range(m):
        a = 0.0
        for j in range(q):
            a += xc[o1 + i * q + j] * phi1[j]
        b = 0.0
        for j in range(m):
            b += xc[oR + i * m + j] * xr2[j]
        ud[i] = a + b
        for j in range(n):
            acc = 0.0
            for k in range(s):
                acc += xc[o1 + i * q + k] * J[k, j]
            for k in range(m + n):
                acc += xc[o1 + i * q + s + k] * c[oN + k * n + j]
            h[i * n + j] = acc
        t12 = 0.0
        for k in range(m + n):
            t12 += xc[o1 + i * q + s + k] * Ndxr1[k]
        tr = 0.0
        for k in range(m):
            tr += xc[oR + i * m + k] * Tinv_xr2[k]
        inner[i] = (-(pg + a_r) * p[n - m + i] - t12) - tr
    if lam_id == 0:
        ud0 = ws[pos : pos + m]
        pos += m
        h0 = ws[pos : pos + m * n]
        pos += m * n
        in0 = ws[pos : pos + m]
        pos += m
        ud0[:] = ud
        h0[:] = h
        in0[:] = inner
        for i in range(m):
            a = 0.0
            b = 0.0
            for k in range(m):
                a += c[oLam + i * m + k] * ud0[k]
                b += c[oLam + i * m + k] * in0[k]
            ud[i] = a
            inner[i] = b
            for j in range(n):
                acc = 0.0
                for k in range(m):
                    acc += c[oLam + i * m + k] * h0[k * n + j]
                h[i * n + j] = acc
    eu = ws[pos : pos + m]
    pos += m
    for i in range(m):
        eu[i] = u[i] - ud[i]
    phi2 = ws[pos : pos + k2]
    pos += k2
    phi2[:s] = F
    phi2[s:] = u
    # Ar x + Theta2 phi2
    v = ws[pos : pos + n]
    pos += n
    for i in range(n):
        a = 0.0
        for j in range(n):
            a += c[oAB + i * (n + m) + j] * x[j]
        b = 0.0
        for j in range(k2):
            b += xc[oT2 + i * k2 + j] * phi2[j]
        v[i] = a + b
    ku = ws[pos : pos + m]
    pos += m
    _mv(c, oKu, m, m, eu, ku)
    cc = ws[pos : pos + m]
    pos += m
    for i in range(m):
        hv = 0.0
        for j in range(n):
            hv += h[i * n + j] * v[j]
        t3 = 0.0
        for j in range(n):
            t3 += xc[oT3 + i * n + j] * p[j]
        cc[i] = ((inner[i] + hv) - 2.0 * t3) - ku[i]
    # dTheta2 = -(h' eu) (G2 phi2)'
    G2phi2 = ws[pos : pos + k2]
    pos += k2
    _mv(c, oG2, k2, k2, phi2, G2phi2)
    for i in range(n):
        hte = 0.0
        for k in range(m):
            hte += h[k * n + i] * eu[k]
        for j in range(k2):
            dxc[oT2 + i * k2 + j] = -hte * G2phi2[j]
    # M = (Lambda) Theta_r T_r^-1
    Mt = ws[pos : pos + m * m]
    pos += m * m
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc += xc[oR + i * m + k] * c[oTi + k * m + j]
            Mt[i * m + j] = acc
    if lam_id == 0:
        LT = ws[pos : pos + m * m]
        pos += m * m
        for i in range(m):
            for j in range(m):
                acc = 0.0
                for k in range(m):
                    acc += c[oLam + i * m + k] * xc[oR + k * m + j]
                LT[i * m + j] = acc
        for i in range(m):
            for j in range(m):
                acc = 0.0
                for k in range(m):
                    acc += LT[i * m + k] * c[oTi + k * m + j]
                Mt[i * m + j] = acc
    w = ws[pos : pos + m]
    pos += m
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += Mt[i * m + j] * r_d[j]
        w[i] = cc[i] + acc
    sig = ws[pos : pos + m]
    pos += m
    sig[:] = 1.0
    du = ws[pos : pos + m]
    pos += m
    r = ws[pos : pos + m]
    pos += m
    r[:] = r_d
    if variant == 0:
        du[:] = w
    else:
        limited = False
        for i in range(m):
            sg = 1.0
            if abs(u[i]) >= u_max and u[i] * w[i] > 0.0:
                sg = 0.0
            aw = abs(w[i])
            if aw > du_max:
                sg = min(sg, du_max / aw)
            sig[i] = sg
            du[i] = sg * w[i]
            if sg != 1.0:
                limited = True
        if variant == 1 and limited:
            dw = ws[pos : pos + m]
            pos += m
            for i in range(m):
                dw[i] = du[i] - w[i]
            if m == 1:
                r[0] = r_d[0] + dw[0] / Mt[0]
            else:
                corr = ws[pos : pos + m]
                pos += m
                _solve_small(Mt, dw, corr, ws[pos : pos + m * m + m], m)
                for i in range(m):
                    r[i] = r_d[i] + corr[i]
    dxc[:n] = dxr1
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += c[oTi + i * m + j] * (r[j] - xr2[j])
        dxc[o2 + i] = acc
        dxc[ou + i] = du[i]
    G3p = ws[pos : pos + n]
    pos += n
    _mv(c, oG3, n, n, p, G3p)
    for i in range(m):
        mp2 = -p[n - m + i]
        for j in range(q):
            dxc[o1 + i * q + j] = mp2 * G1phi1[j]
        for j in range(m):
            dxc[oR + i * m + j] = mp2 * Grxr2[j]
        for j in range(n):
            dxc[oT3 + i * n + j] = eu[i] * G3p[j]
    out[:n] = e
    for i in range(m):
        out[n + i] = eu[i]
        out[n + m + i] = ud[i]
        out[n + 2 * m + i] = r[i]
        out[n + 3 * m + i] = w[i]
        out[n + 4 * m + i] = du[i]
        out[n + 5 * m + i] = sig[i]


@kernel
def theta_r_ok(T, tol):  # pragma: no cover - compiled
    """The Theta_r check of §3.5 (flag F21): finite and ``sigma_min(T) >= tol sigma_max(T)``
    (``|T| > 1e-300`` for m = 1), the singular values by cyclic Jacobi on ``T' T``."""
    m = T.shape[0]
    for i in range(m):
        for j in range(m):
            if not math.isfinite(T[i, j]):
                return False
    if m == 1:
        return abs(T[0, 0]) > 1e-300
    G = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc += T[k, i] * T[k, j]
            G[i, j] = acc
    for _sweep in range(60):
        off = 0.0
        for p in range(m):
            for q in range(p + 1, m):
                off += G[p, q] * G[p, q]
        if off == 0.0:
            break
        for p in range(m):
            for q in range(p + 1, m):
                if G[p, q] == 0.0:
                    continue
                theta = (G[q, q] - G[p, p]) / (2.0 * G[p, q])
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):
                    gkp = G[k, p]
                    gkq = G[k, q]
                    G[k, p] = c * gkp - s * gkq
                    G[k, q] = s * gkp + c * gkq
                for k in range(m):
                    gpk = G[p, k]
                    gqk = G[q, k]
                    G[p, k] = c * gpk - s * gqk
                    G[q, k] = s * gpk + c * gqk
    lo = math.inf
    hi = 0.0
    for i in range(m):
        ev = max(G[i, i], 0.0)
        lo = min(lo, ev)
        hi = max(hi, ev)
    return math.sqrt(lo) >= tol * math.sqrt(hi)


_SIGNATURE = (
    "void(f8[::1], f8[::1], f8[::1], f8[:, ::1], f8[::1], f8[::1], i8[::1], f8, f8, "
    "f8[::1], f8[::1])"
)


@export("compensator_rates", _SIGNATURE)
@kernel
def compensator_rates(xc, x, F, J, r_d, c, dims, u_max, du_max, dxc, out):  # pragma: no cover
    """Entry point of :func:`compensator_core` (callable from Python, AOT-exported)."""
    ws = np.empty(workspace_size(dims[0], dims[1], dims[2]))
    compensator_core(xc, x, F, J, r_d, c, dims, u_max, du_max, dxc, out, ws)


def warm_up() -> None:
    """Compile (or load from the cache) once: a 1-input, 2-state compensator."""
    n, m, s = 2, 1, 1
    q = s + m + n
    size = n * n + (m + n) * n + n * (n + m) + m * m + q * q + m * m + (s + m) ** 2 + n * n
    c = np.ones(size + 2 * m * m)
    dims = np.array([n, m, s, 1, 1], dtype=np.int64)
    nx = n + 2 * m + m * q + m * m + n * (s + m) + m * n
    compensator_rates(
        np.zeros(nx), np.zeros(n), np.zeros(s), np.zeros((s, n)), np.zeros(m), c, dims,
        1.0, 1.0, np.zeros(nx), np.zeros(n + 6 * m),
    )  # fmt: skip


__all__ = [
    "VARIANT_CODES", "compensator_core", "compensator_rates", "pack_constants", "theta_r_ok",
    "workspace_size",
    "warm_up",
]  # fmt: skip
