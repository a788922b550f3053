"""One step of the flyable quadrotor, compiled: outer loop, Theorem 3.3.1, PWM limits, plant.

:func:`quadrotor_tick` is what :meth:`refswarm.agents.quadrotor_flight.FlyableQuadrotor.step`
runs every controller step ``dt`` (5 ms by default), fused into one call:

1. the position outer loop (docs/ch03-quadrotor.md §6,
   :func:`refswarm.agents.control.position.attitude_targets`) and the desired reference input
   ``r_s,d = [phi_c, theta_c, psi_d, z_d]``;
2. the Theorem 3.3.1 controller in reference form R12
   (:class:`refswarm.agents.control.quadrotor.QuadrotorController`: reference (3.15) with the
   input lag, errors (3.24)-(3.25), DSC filters (3.27), (3.32), the adaptive laws (3.30),
   (3.39), ``phibar_2`` (3.38) and the command ``p2 = Lambda Theta_2 phi_2`` (3.36));
3. the sampled amplitude/rate box of the PWM^2 command and, when the command leaves it, the
   affine map ``p2 = h0 + H1 r_s`` (docs/ch03-quadrotor.md §3.10) and the reshaped reference
   input of the limit mode (``reshape``, ``reshape-exact``, ``clip``; ``none`` applies no box);
4. the zero-order-hold step: RK4 of the plant (3.4)-(3.13)
   (:meth:`refswarm.dynamics.quadrotor.Quadrotor.step_held`), Euler for the controller state,
   the held command stored.

:func:`quadrotor_steps` runs the several steps of one team-reference tick in one call (what
:class:`refswarm.agents.vehicle_kinds.QuadrotorMover` uses), with the command statistics the
mover reports; it gives the bits of as many :func:`quadrotor_tick` calls.

The Python forms stay the one general implementation (reproductions, signals, R8) and the test
oracle of this kernel (``FlyableQuadrotor(..., compiled=False)``); the kernel repeats them
operation by operation, with every matrix-vector product summed ``j = 0, 1, ...`` (no BLAS) and
the small solve by Gaussian elimination with partial pivoting.

State ``z`` (124) = ``[x (16), x_c (104, R12), p2 (4)]`` as in ``FlyableQuadrotor.state``;
``sp = [p_NED (3), v_NED (3), a_NED (3), yaw]``; ``qc`` the constants of :func:`pack_constants`;
``znew`` receives the new state; ``info = [status, limited, tilt, scale, fallback, p2* (4),
r_s (4), p2 commanded before the final clamp (4)]`` with status 0 ok, 1 singular attitude
(``|c_phi c_theta| < cos_min``, the value in ``info[2]``), 2 non-finite state.
"""

from __future__ import annotations

import math

import numpy as np

from refswarm.agents.control.compensator_kernel import _solve_small
from refswarm.dynamics.compiled import export, kernel

N_PLANT = 16
N_CTRL = 104
N_STATE = N_PLANT + N_CTRL + 4
N_INFO = 17
MODES = {"reshape": 0, "reshape-exact": 1, "clip": 2, "none": 3}
STATUS_OK, STATUS_SINGULAR, STATUS_DIVERGED = 0, 1, 2

# offsets into the constants ``qc`` (pack_constants)
_KSZ, _W2, _ARM, _ITR, _G1, _G2, _G3, _IT1, _IT2 = 0, 1, 5, 9, 13, 17, 21, 25, 29
_GA1, _GA2, _SIG1, _SIG2, _COSMIN, _GRAV = 37, 45, 57, 58, 59, 60
_POS = 61  # kp, kv, kpz, kvz, tilt_max, min_lift, g of the position loop
_MODE, _P2MAX, _BOX, _DT = 68, 69, 70, 71
_AIN, _INVT, _PC, _LAM, _SWT = 72, 88, 92, 101, 117
N_QC = 121
# offsets into z
_XC = N_PLANT
_UR, _CHI1, _CHI2, _TH1, _TH2, _P2 = 24, 28, 32, 40, 72, 120
_PIT = (3, 0, 1, 2)


def pack_constants(controller, config, plant, box: float, dt: float) -> np.ndarray:
    """The kernel's constants from the objects the numpy step reads (the same floats)."""
    d = controller.design
    if d.T_r is None:
        raise ValueError("the compiled flyable step needs the R12 reference form (T_r given)")
    pos = config.position
    lim = config.limits
    p = plant.params
    c = (p.kappa_C, p.g, p.s_T / p.m, (p.iy - p.iz) / p.ix, 1.0 / p.ix)
    c += ((p.iz - p.ix) / p.iy, 1.0 / p.iy, (p.ix - p.iy) / p.iz, 1.0 / p.iz)
    from refswarm.dynamics.quadrotor import LAMBDA

    parts = [
        [d.k_sz], controller._w2, d.A_rm, controller._invTr, d.G1, d.G2, d.G3,
        controller._invT1, controller._invT2, d.Gamma1, d.Gamma2,
        [d.sigma1, d.sigma2, d.cos_min, d.g],
        [pos.kp, pos.kv, pos.kpz, pos.kvz, pos.tilt_max, pos.min_lift, pos.g],
        [MODES[lim.mode], lim.p2_max, box, dt],
        plant._A_in.ravel(), plant._invT, c, LAMBDA.ravel(),
        controller._S * controller._w2 * controller._invTr,
    ]  # fmt: skip
    qc = np.ascontiguousarray(np.concatenate([np.asarray(a, dtype=float) for a in parts]))
    assert qc.size == N_QC
    return qc


@kernel
def _wrap(a):  # pragma: no cover - compiled
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@kernel
def _reference_input(z, sp, qc, rsd):  # pragma: no cover - compiled
    """``FlyableQuadrotor.reference_input``: fills ``rsd`` (4); returns the tilt."""
    sf, cf = math.sin(z[3]), math.cos(z[3])
    st, ct = math.sin(z[4]), math.cos(z[4])
    sp_, cp = math.sin(z[5]), math.cos(z[5])
    u, v, w = z[6], z[7], z[8]
    vn = ct * cp * u + (sf * st * cp - cf * sp_) * v + (cf * st * cp + sf * sp_) * w
    ve = ct * sp_ * u + (sf * st * sp_ + cf * cp) * v + (cf * st * sp_ - sf * cp) * w
    vd = -st * u + sf * ct * v + cf * ct * w
    # attitude_targets (docs/ch03-quadrotor.md §6)
    kp, kv, kpz, kvz = qc[_POS], qc[_POS + 1], qc[_POS + 2], qc[_POS + 3]
    tilt_max, min_lift, g = qc[_POS + 4], qc[_POS + 5], qc[_POS + 6]
    aN = sp[6] + kv * (sp[3] - vn) + kp * (sp[0] - z[0])
    aE = sp[7] + kv * (sp[4] - ve) + kp * (sp[1] - z[1])
    aD = sp[8] + kvz * (sp[5] - vd) + kpz * (sp[2] - z[2])
    lift = max(g - aD, min_lift * g)
    sy, cy = math.sin(z[5]), math.cos(z[5])
    ax = cy * aN + sy * aE
    ay = -sy * aN + cy * aE
    a_max = lift * math.tan(tilt_max)
    ah = math.hypot(ax, ay)
    if ah > a_max:
        scale = a_max / ah
        ax *= scale
        ay *= scale
    rsd[1] = math.atan2(-ax, lift)
    rsd[0] = math.atan2(ay, math.hypot(ax, lift))
    tilt = math.atan2(math.hypot(ax, ay), lift)
    psi_ref = z[_XC + 2]
    rsd[2] = psi_ref + _wrap(sp[9] - psi_ref)  # docs/ch03-quadrotor.md §7.12
    rsd[3] = sp[2]
    return tilt


@kernel
def _core(z, xrefdd, qc, ev, a1, a2, phi1, etau, dth1, dth1phi1, w0, trig):  # pragma: no cover
    """``QuadrotorController._core`` (§3.8 steps 1-5); returns 1 at a singular attitude."""
    ksz = qc[_KSZ]
    phi, th, psi = z[3], z[4], z[5]
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(th), math.cos(th)
    cc = cf * ct
    if abs(cc) < qc[_COSMIN]:
        trig[4] = abs(cc)
        return 1
    tt = st / ct
    sct = sf * ct
    u, v, w, p, q, r = z[6], z[7], z[8], z[9], z[10], z[11]
    R = z[_XC : _XC + 8]
    # (3.24)
    r20, r21, r22, r23 = R[4], R[5], R[6], ksz * R[7]
    r30, r31, r32, r33 = xrefdd[0], xrefdd[1], xrefdd[2], ksz * xrefdd[3]
    e0, e1, e2, e3 = R[0] - phi, R[1] - th, R[2] - psi, ksz * (R[3] - z[2])
    dphi = p + (q * sf + r * cf) * tt
    dth = q * cf - r * sf
    m12 = -sf * dphi
    m13 = cc * dphi - sf * st * dth
    m22 = -cf * dphi
    m23 = -sct * dphi - cf * st * dth
    m33 = (sct * dphi + cf * st * dth) / (cc * cc)
    m03 = -ct * dth
    # J_3^T e_p
    jt0 = e0
    jt1 = sf * tt * e0 + cf * e1 + sf / ct * e2
    jt2 = cf * tt * e0 - sf * e1 + cf / ct * e2
    jt3 = cc * e3
    # (3.27), (3.34)
    g0, g1_, g2_ = qc[_G1] * e0, qc[_G1 + 1] * e1, qc[_G1 + 2] * e2
    g3 = qc[_G1 + 3] * e3 + ksz * (u * st - v * sct)
    C1 = z[_CHI1 : _CHI1 + 4]
    a1[0] = g0 - st * g2_ + 0.5 * jt0 - C1[0]
    a1[1] = cf * g1_ + sct * g2_ + 0.5 * jt1 - C1[1]
    a1[2] = -sf * g1_ + cc * g2_ + 0.5 * jt2 - C1[2]
    a1[3] = g3 / cc + 0.5 * jt3 - C1[3]
    # (3.25)
    ev[0] = r20 - st * r22 + C1[0] - p
    ev[1] = cf * r21 + sct * r22 + C1[1] - q
    ev[2] = -sf * r21 + cc * r22 + C1[2] - r
    ev[3] = r23 / cc + C1[3] - ksz * w
    # (3.33), (3.32), (3.35)
    it1 = _IT1
    g2o = _G2
    a2[0] = q * r
    a2[1] = p * r
    a2[2] = p * q
    a2[3] = p * v - q * u
    a2[4] = m03 * r22 + a1[0] * qc[it1] + jt0 + qc[g2o] * ev[0]
    a2[5] = m12 * r21 + m13 * r22 + a1[1] * qc[it1 + 1] + jt1 + qc[g2o + 1] * ev[1]
    a2[6] = m22 * r21 + m23 * r22 + a1[2] * qc[it1 + 2] + jt2 + qc[g2o + 2] * ev[2]
    a2[7] = m33 * r23 - ksz * qc[_GRAV] * cc + a1[3] * qc[it1 + 3] + jt3 + qc[g2o + 3] * ev[3]
    for i in range(8):
        a2[i] = a2[i] - z[_CHI2 + i]
    # (3.31)
    for i in range(4):
        phi1[i] = z[_CHI2 + i] + 0.0
    phi1[4] = z[_CHI2 + 4] + (r30 - st * r32)
    phi1[5] = z[_CHI2 + 5] + (cf * r31 + sct * r32)
    phi1[6] = z[_CHI2 + 6] + (-sf * r31 + cc * r32)
    phi1[7] = z[_CHI2 + 7] + r33 / cc
    # (3.28), (3.30)
    th1phi1 = np.empty(4)
    for i in range(4):
        acc = 0.0
        for j in range(8):
            acc += z[_TH1 + 8 * i + j] * phi1[j]
        th1phi1[i] = acc
    for i in range(4):
        etau[i] = th1phi1[_PIT[i]] - z[12 + i]
    gdot = 0.0
    for j in range(8):
        gdot += (phi1[j] * qc[_GA1 + j]) * phi1[j]
    for i in range(4):
        for j in range(8):
            dth1[8 * i + j] = ev[i] * (phi1[j] * qc[_GA1 + j])
        dth1phi1[i] = ev[i] * gdot
    s1 = qc[_SIG1]
    if s1 != 0.0:
        lk = s1 * (ev[0] * ev[0] + ev[1] * ev[1] + ev[2] * ev[2] + ev[3] * ev[3])
        for i in range(4):
            for j in range(8):
                dth1[8 * i + j] -= lk * z[_TH1 + 8 * i + j]
            dth1phi1[i] -= lk * th1phi1[i]
    w0[0] = m03 * r32
    w0[1] = m12 * r31 + m13 * r32
    w0[2] = m22 * r31 + m23 * r32
    w0[3] = m33 * r33
    trig[0], trig[1], trig[2], trig[3] = sf, cf, st, ct
    return 0


@kernel
def _finish(z, qc, ev, a2, etau, dth1phi1, w0, trig, xrefddd, phi2, p2):  # pragma: no cover
    """``QuadrotorController._finish`` without the rates: ``phi_2`` (3.37)-(3.38), ``p2`` (3.36)."""
    sf, cf, st, ct = trig[0], trig[1], trig[2], trig[3]
    cc = cf * ct
    ksz = qc[_KSZ]
    z0, z1, z2, z3 = xrefddd[0], xrefddd[1], xrefddd[2], ksz * xrefddd[3]
    vec = np.empty(8)
    for i in range(8):
        vec[i] = a2[i] * qc[_IT2 + i]
    vec[4] += w0[0] + z0 - st * z2
    vec[5] += w0[1] + cf * z1 + sf * ct * z2
    vec[6] += w0[2] - sf * z1 + cc * z2
    vec[7] += w0[3] + z3 / cc
    inner = np.empty(4)
    for i in range(4):
        acc = 0.0
        for j in range(8):
            acc += z[_TH1 + 8 * i + j] * vec[j]
        inner[i] = dth1phi1[i] + acc
    for i in range(4):
        phi2[i] = z[12 + i]
        phi2[4 + i] = ev[i]
        phi2[8 + i] = inner[_PIT[i]] + qc[_G3 + i] * etau[i]
    t2 = np.empty(4)
    for i in range(4):
        acc = 0.0
        for j in range(12):
            acc += z[_TH2 + 12 * i + j] * phi2[j]
        t2[i] = acc
    _lam(qc, t2, p2)


@kernel
def _lam(qc, y, out):  # pragma: no cover - compiled
    """``out = Lambda y`` (3.12)."""
    for i in range(4):
        acc = 0.0
        for j in range(4):
            acc += qc[_LAM + 4 * i + j] * y[j]
        out[i] = acc


@kernel
def _pack(z, qc, xrefdd, dur, a1, a2, dth1, etau, phi2, dxc):  # pragma: no cover - compiled
    """``QuadrotorController._pack`` with the rate (3.39) of ``Theta_2`` at ``phi2``."""
    for i in range(4):
        dxc[i] = z[_XC + 4 + i]
        dxc[4 + i] = xrefdd[i]
        dxc[8 + i] = dur[i]
        dxc[12 + i] = a1[i] * qc[_IT1 + i]
    for i in range(8):
        dxc[16 + i] = a2[i] * qc[_IT2 + i]
    for k in range(32):
        dxc[24 + k] = dth1[k]
    lk = 0.0
    s2 = qc[_SIG2]
    if s2 != 0.0:
        lk = s2 * (etau[0] * etau[0] + etau[1] * etau[1] + etau[2] * etau[2] + etau[3] * etau[3])
    for i in range(4):
        for j in range(12):
            val = etau[i] * (phi2[j] * qc[_GA2 + j])
            if s2 != 0.0:
                val -= lk * z[_TH2 + 12 * i + j]
            dxc[56 + 12 * i + j] = val


@kernel
def _affine_map(z, qc, trig, Q, H1):  # pragma: no cover - compiled
    """``QuadrotorController.affine_map``: ``Q`` and ``H1`` (4 x 4, row-major) of §3.10."""
    sf, cf, st, ct = trig[0], trig[1], trig[2], trig[3]
    J = np.zeros(16)
    J[0], J[2] = 1.0, -st
    J[5], J[6] = cf, sf * ct
    J[9], J[10] = -sf, cf * ct
    J[15] = 1.0 / (cf * ct)
    M = np.empty(16)
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for k in range(4):
                acc += z[_TH1 + 8 * i + 4 + k] * J[4 * k + j]
            M[4 * i + j] = acc
    for i in range(4):
        for j in range(4):
            Q[4 * i + j] = M[4 * _PIT[i] + j] * qc[_SWT + j]
    T = np.empty(16)
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for k in range(4):
                acc += z[_TH2 + 12 * i + 8 + k] * Q[4 * k + j]
            T[4 * i + j] = acc
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for k in range(4):
                acc += qc[_LAM + 4 * i + k] * T[4 * k + j]
            H1[4 * i + j] = acc


@kernel
def _mv4(A, v, out):  # pragma: no cover - compiled
    for i in range(4):
        acc = 0.0
        for j in range(4):
            acc += A[4 * i + j] * v[j]
        out[i] = acc


@kernel
def _rates(x, b, qc, out):  # pragma: no cover - compiled
    """``refswarm.dynamics.quadrotor._rates``: (3.4)-(3.13) with the input term ``b``."""
    kc, g, sTm = qc[_PC], qc[_PC + 1], qc[_PC + 2]
    a1, b1, a2, b2, a3, b3 = (
        qc[_PC + 3], qc[_PC + 4], qc[_PC + 5], qc[_PC + 6], qc[_PC + 7], qc[_PC + 8],
    )  # fmt: skip
    sf, cf = math.sin(x[3]), math.cos(x[3])
    st, ct = math.sin(x[4]), math.cos(x[4])
    sp, cp = math.sin(x[5]), math.cos(x[5])
    u, v, w, pr, qr, rr = x[6], x[7], x[8], x[9], x[10], x[11]
    tth = st / ct
    sfst = sf * st
    cfst = cf * st
    qs_rc = sf * qr + cf * rr
    out[0] = ct * cp * u + (sfst * cp - cf * sp) * v + (cfst * cp + sf * sp) * w
    out[1] = ct * sp * u + (sfst * sp + cf * cp) * v + (cfst * sp - sf * cp) * w
    out[2] = -st * u + sf * ct * v + cf * ct * w
    out[3] = pr + qs_rc * tth
    out[4] = cf * qr - sf * rr
    out[5] = qs_rc / ct
    out[6] = kc * (rr * v - qr * w) - g * st
    out[7] = kc * (pr * w - rr * u) + g * ct * sf
    out[8] = kc * (qr * u - pr * v) + g * ct * cf + sTm * x[12]
    out[9] = a1 * qr * rr + b1 * x[13]
    out[10] = a2 * pr * rr + b2 * x[14]
    out[11] = a3 * pr * qr + b3 * x[15]
    for i in range(4):
        out[12 + i] = b[i] - qc[_INVT + i] * x[12 + i]


@kernel
def _step_held(z, p2, qc, h, xn):  # pragma: no cover - compiled
    """``Quadrotor.step_held``: one RK4 step of the plant with ``p2`` held."""
    b = np.empty(4)
    for i in range(4):
        acc = 0.0
        for j in range(4):
            acc += qc[_AIN + 4 * i + j] * p2[j]
        b[i] = acc
    n = N_PLANT
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    xs = np.empty(n)
    _rates(z, b, qc, k1)
    hh = 0.5 * h
    for i in range(n):
        xs[i] = z[i] + hh * k1[i]
    _rates(xs, b, qc, k2)
    for i in range(n):
        xs[i] = z[i] + hh * k2[i]
    _rates(xs, b, qc, k3)
    for i in range(n):
        xs[i] = z[i] + h * k3[i]
    _rates(xs, b, qc, k4)
    h6 = h / 6.0
    for i in range(n):
        xn[i] = z[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@kernel
def _tick(z, sp, qc, znew, info):  # pragma: no cover - compiled
    """One controller step from ``z`` into ``znew``; see the module docstring."""
    rsd = np.empty(4)
    tilt = _reference_input(z, sp, qc, rsd)
    info[0] = 0.0
    info[1] = 0.0
    info[2] = tilt
    info[3] = 1.0
    info[4] = 0.0
    # reference (3.15) with the input lag (R12)
    xrefdd = np.empty(4)
    xrefddd = np.empty(4)
    dur = np.empty(4)
    for i in range(4):
        w2, A, itr = qc[_W2 + i], qc[_ARM + i], qc[_ITR + i]
        drive = z[_UR + i]
        dur[i] = (rsd[i] - drive) * itr
        xrefdd[i] = w2 * (drive - z[_XC + i]) - A * z[_XC + 4 + i]
        xrefddd[i] = w2 * (dur[i] - z[_XC + 4 + i]) - A * xrefdd[i]
    ev = np.empty(4)
    a1 = np.empty(4)
    a2 = np.empty(8)
    phi1 = np.empty(8)
    etau = np.empty(4)
    dth1 = np.empty(32)
    dth1phi1 = np.empty(4)
    w0 = np.empty(4)
    trig = np.empty(5)
    if _core(z, xrefdd, qc, ev, a1, a2, phi1, etau, dth1, dth1phi1, w0, trig) != 0:
        info[0] = 1.0
        info[2] = trig[4]
        return
    phi2 = np.empty(12)
    p2s = np.empty(4)
    _finish(z, qc, ev, a2, etau, dth1phi1, w0, trig, xrefddd, phi2, p2s)
    for i in range(4):
        info[5 + i] = p2s[i]
        info[9 + i] = rsd[i]
        info[13 + i] = p2s[i]
    dxc = np.empty(N_CTRL)
    p2 = np.empty(4)
    mode = int(qc[_MODE])
    inside = True
    lo = np.empty(4)
    hi = np.empty(4)
    if mode != 3:
        box, top = qc[_BOX], qc[_P2MAX]
        for i in range(4):
            prev = z[_P2 + i]
            lo[i] = max(prev - box, 0.0)
            hi[i] = min(prev + box, top)
            if not (lo[i] <= p2s[i] <= hi[i]):
                inside = False
    if inside:
        _pack(z, qc, xrefdd, dur, a1, a2, dth1, etau, phi2, dxc)
        p2[:] = p2s
    else:
        info[1] = 1.0
        Q = np.empty(16)
        H1 = np.empty(16)
        _affine_map(z, qc, trig, Q, H1)
        t4 = np.empty(4)
        _mv4(H1, rsd, t4)
        h0 = np.empty(4)
        for i in range(4):
            h0[i] = p2s[i] - t4[i]
        rs = np.empty(4)
        rs[:] = rsd
        scratch = np.empty(20)
        if mode == 0:  # reshape: r_s = u_r + lam (r_s,d - u_r)
            ur = z[_UR : _UR + 4]
            _mv4(H1, ur, t4)
            p2a = np.empty(4)
            ok = True
            for i in range(4):
                p2a[i] = h0[i] + t4[i]
                if not (p2a[i] >= lo[i] and p2a[i] <= hi[i]):
                    ok = False
            if ok:
                lam = 1.0
                for i in range(4):
                    dp = p2s[i] - p2a[i]
                    if dp > 0.0 and p2s[i] > hi[i]:
                        lam = min(lam, (hi[i] - p2a[i]) / dp)
                    elif dp < 0.0 and p2s[i] < lo[i]:
                        lam = min(lam, (lo[i] - p2a[i]) / dp)
                scale = max(lam, 0.0)
                info[3] = scale
                for i in range(4):
                    rs[i] = ur[i] + scale * (rsd[i] - ur[i])
            else:  # invert exactly onto the nearest admissible command (2.73)
                info[3] = 0.0
                info[4] = 1.0
                dt_ = np.empty(4)
                for i in range(4):
                    dt_[i] = min(max(p2a[i], lo[i]), hi[i]) - p2a[i]
                sol = np.empty(4)
                _solve_small(H1, dt_, sol, scratch, 4)
                finite = True
                for i in range(4):
                    finite = finite and math.isfinite(sol[i])
                for i in range(4):
                    rs[i] = ur[i] + sol[i] if finite else ur[i]
            _mv4(H1, rs, t4)
            for i in range(4):
                p2[i] = min(max(h0[i] + t4[i], lo[i]), hi[i])
        else:
            any_dw = False
            dw = np.empty(4)
            for i in range(4):
                p2[i] = min(max(p2s[i], lo[i]), hi[i])
                dw[i] = p2[i] - p2s[i]
                any_dw = any_dw or dw[i] != 0.0
            if mode == 1:  # reshape-exact: r_s = r_s,d + H1^-1 (p2_sat - p2*) (2.73)
                sol = np.empty(4)
                _solve_small(H1, dw, sol, scratch, 4)
                finite = True
                for i in range(4):
                    finite = finite and math.isfinite(sol[i])
                if not finite:  # H1 singular: plain clipping
                    info[4] = 1.0
                elif any_dw:
                    for i in range(4):
                        rs[i] = rsd[i] + sol[i]
        # QuadrotorController.evaluate_with at r_s
        dr = np.empty(4)
        for i in range(4):
            dr[i] = rs[i] - rsd[i]
            dur[i] = (rs[i] - z[_UR + i]) * qc[_ITR + i]
        _mv4(Q, dr, t4)
        for i in range(4):
            phi2[8 + i] += t4[i]
        _pack(z, qc, xrefdd, dur, a1, a2, dth1, etau, phi2, dxc)
        _mv4(H1, dr, t4)
        for i in range(4):
            info[9 + i] = rs[i]
            info[13 + i] = p2s[i] + t4[i]
    # zero-order hold: RK4 plant, Euler controller, held command
    h = qc[_DT]
    _step_held(z, p2, qc, h, znew)
    for i in range(N_CTRL):
        znew[_XC + i] = z[_XC + i] + h * dxc[i]
    for i in range(4):
        znew[_P2 + i] = p2[i]
    total = 0.0
    for i in range(N_STATE):
        total += znew[i]
    if not math.isfinite(total):
        info[0] = 2.0


_SIGNATURE = "void(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1])"


@export("quadrotor_tick", _SIGNATURE)
@kernel
def quadrotor_tick(z, sp, qc, znew, info):  # pragma: no cover - compiled
    """One controller step from ``z`` into ``znew``; see the module docstring."""
    _tick(z, sp, qc, znew, info)


_STEPS_SIGNATURE = "void(f8[::1], f8[::1], f8[::1], i8, f8[::1], f8[::1])"


@export("quadrotor_steps", _STEPS_SIGNATURE)
@kernel
def quadrotor_steps(z, rows, qc, m, stats, info):  # pragma: no cover - compiled
    """``m`` steps of :func:`quadrotor_tick` in place on ``z``, the setpoint of step ``s``
    being ``rows = [p, v, a, j (NED, 3 each), yaw]`` advanced by its own derivatives over
    ``tau = s dt``: ``p + v tau + (tau^2/2) a``, ``v + a tau``, ``a + j tau``.

    ``stats = [limited steps, smallest p2, largest p2, largest |dp2|/dt, violations, p2 bound,
    per-step change bound, steps done]``: the first five updated from the command before the
    final clamp (``info[13:17]`` at a limited step, else the applied ``p2``); a violation is a
    step whose command leaves ``[0, bound]`` (-1e-12 below 0) or changes by more than the
    change bound.  At a failing step ``z`` holds the state of the steps done.
    """
    h = qc[_DT]
    sp = np.empty(10)
    znew = np.empty(N_STATE)
    sp[9] = rows[12]
    stats[7] = 0.0
    for s in range(m):
        tau = s * h
        half = 0.5 * tau * tau
        for i in range(3):
            sp[i] = rows[i] + rows[3 + i] * tau + half * rows[6 + i]
            sp[3 + i] = rows[3 + i] + rows[6 + i] * tau
            sp[6 + i] = rows[6 + i] + rows[9 + i] * tau
        _tick(z, sp, qc, znew, info)
        if info[0] != 0.0:
            return
        lo, hi, rate = math.inf, -math.inf, 0.0
        for i in range(4):
            c = info[13 + i] if info[1] != 0.0 else znew[_P2 + i]
            lo = min(lo, c)
            hi = max(hi, c)
            rate = max(rate, abs(c - z[_P2 + i]))
        stats[0] += info[1]
        stats[1] = min(stats[1], lo)
        stats[2] = max(stats[2], hi)
        stats[3] = max(stats[3], rate / h)
        if lo < -1e-12 or hi > stats[5] or rate > stats[6]:
            stats[4] += 1.0
        z[:] = znew
        stats[7] += 1.0


def warm_up() -> None:
    """Compile (or load from the cache) once: a step of the default flyable vehicle and a
    tick of the default quadrotor mover."""
    from refswarm.agents.quadrotor_flight import FlyableQuadrotor, Setpoint, flyable_configuration
    from refswarm.agents.vehicle_kinds import Setpoint as TeamSetpoint
    from refswarm.agents.vehicle_kinds import make_mover
    from refswarm.dynamics.quadrotor import Quadrotor, QuadrotorParams, hover_state

    nominal = QuadrotorParams(convention="P")
    veh = FlyableQuadrotor(
        flyable_configuration(nominal), Quadrotor(nominal), hover_state(nominal, (0, 0, -1.0))
    )
    veh.step(Setpoint(np.array([5.0, 0.0, -3.0])))
    sp = TeamSetpoint(np.zeros(2), np.array([1.0, 0.0]), np.zeros(2), np.zeros(2))
    make_mover("quadrotor", 2, np.zeros(2), np.array([1.0, 0.0]), {}).step(sp, 0.01, sp)


__all__ = ["N_INFO", "N_STATE", "pack_constants", "quadrotor_steps", "quadrotor_tick", "warm_up"]
