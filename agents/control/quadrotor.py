"""Theorem 3.3.1: direct adaptive attitude/altitude control of the quadrotor (Section 3.3).

The controller makes roll, pitch, yaw and a scaled altitude ``k_sz z`` follow a reference
system of four second-order oscillators (3.14)-(3.23), by backstepping with dynamic surface
control (DSC filters ``chi_1``, ``chi_2``) and two adaptive laws ``Theta_1``, ``Theta_2``.
Equations are those rebuilt in spec ch03 §3 (the printed text lost dots, hats and tildes);
the typo register of docs/ch03-quadrotor.md §3.9 is applied, each correction cited where it is used:

- C1  (3.35) carries ``J_3^T e_p`` (printed ``J_3^{-1} e_p``);
- C2  ``T_2`` is 8 x 8 (here a vector of 8 time constants);
- C3  ``M_44 = s_T m / k_sz`` (printed ``m k_sz``), used by :func:`theta_star`;
- C4  no transpose on the bracket of (3.34);
- C5  ``Theta_1(x_r, x, Theta_1)`` in (3.38) is ``dTheta_1/dt`` of (3.30) at the same instant;
- C6  ``J_3^{-1} x_r3(x_r, r_s)`` in (3.38) is ``J_3^{-1} dx_r3/dt``;
- C7  the left-hand side of (3.38) is the third block ``phibar_2`` of ``phi_2``;
- C8  ``x_r3 = dx_r2/dt``;
- C9  ``e_tau`` of (3.28) uses ``taubar = [f_z, tau]``;
- C10 ``Theta_12`` = rows 1-4, columns 5-8 of ``Theta_1``;
- C11 the ``B`` of (3.28)-(3.29), (3.43)-(3.44) is the permutation ``Pi``;
- C12 ``Theta_2^* = gm^-2 B_mix^-1 T [T^-1 | Pi^T M^-1 | I_4]`` (:func:`theta_star`).

Reference forms (docs/ch03-quadrotor.md §2.4): ``"R8"`` is the text's (3.15) driven by ``r_s`` (needs ``r_s`` and
``dr_s/dt``); ``"R12"`` adds the input lag ``dr/dt = T_r^{-1}(r_s - u_r)`` of Chapter 2 (2.31),
which makes the command ``p2`` affine in ``r_s`` (:meth:`QuadrotorController.command_map`), the
structure that Theorem 2.4.1's reference reshaping needs (docs/ch03-quadrotor.md §3.10).

Controller state (92 + reference)::

    [x_ref (4), dx_ref (4), (u_r (4) in R12), chi_1 (4), chi_2 (8), Theta_1 (4x8), Theta_2 (4x12)]

with ``Theta`` stored row-major.  Learning rates, gains and filter constants are diagonal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from refswarm.dynamics.integrate import SimulationDiverged
from refswarm.dynamics.quadrotor import LAMBDA, QuadrotorParams

#: Permutation Pi of (3.29): ``Pi taubar = [tau_phi, tau_theta, tau_psi, f_z]``.
PI = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0]], dtype=float)
#: Index form of Pi^T: ``(Pi^T y) = y[_PIT]`` = [y4, y1, y2, y3].
_PIT = np.array([3, 0, 1, 2])


class SingularAttitude(SimulationDiverged):
    """``|cos(phi) cos(theta)|`` fell below the design's guard (J_3 of (3.26) is singular)."""


def _vec(value, n: int, name: str, positive: bool = True) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or a vector of {n} diagonal entries")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    if positive and not np.all(arr > 0.0):
        raise ValueError(f"{name} must be positive definite (all diagonal entries > 0)")
    return arr


@dataclass(frozen=True)
class QuadrotorControllerDesign:
    """Gains and reference dynamics of Theorem 3.3.1 (all matrices diagonal).

    Attributes
    ----------
    k_sz : float
        Altitude scaling of Section 3.3; the sign rule ``s_T k_sz > 0`` (spec M4) makes ``M > 0``:
        positive for convention L, negative for P.
    omega0, A_rm : 4-vectors
        Reference oscillators (3.15): ``omega_0`` and ``A_rm = 2 zeta omega_0`` per channel
        ``(phi, theta, psi, z)``.
    T_r : 4-vector or None
        Input lag of reference form R12; None selects R8.
    G1, G2, G3 : 4-vectors
        Backstepping gains (3.27), (3.32), (3.38).
    T1 : 4-vector, T2 : 8-vector
        DSC filter constants (3.27), (3.32) (C2: ``T_2`` is 8 x 8).
    Gamma1 : 8-vector, Gamma2 : 12-vector
        Learning rates of (3.30) and (3.39); zeros give the known-parameter controller.
    sigma1, sigma2 : float
        Leakage of (3.30), (3.39) (``sigma ||e||^2 Theta`` form).
    cos_min : float
        Guard: evaluation raises :class:`SingularAttitude` when ``|c_phi c_theta| < cos_min``.
    g : float
        Gravity, a known constant of (3.33).
    """

    k_sz: float = 0.1
    omega0: np.ndarray = field(default_factory=lambda: np.full(4, 10.2))
    A_rm: np.ndarray = field(default_factory=lambda: np.full(4, 38.8))
    T_r: np.ndarray | None = None
    G1: np.ndarray = field(default_factory=lambda: np.full(4, 10.0))
    G2: np.ndarray = field(default_factory=lambda: np.full(4, 10.0))
    G3: np.ndarray = field(default_factory=lambda: np.full(4, 10.0))
    T1: np.ndarray = field(default_factory=lambda: np.full(4, 0.01))
    T2: np.ndarray = field(default_factory=lambda: np.full(8, 0.01))
    Gamma1: np.ndarray = field(default_factory=lambda: np.ones(8))
    Gamma2: np.ndarray = field(default_factory=lambda: np.full(12, 1e-6))
    sigma1: float = 0.0
    sigma2: float = 0.0
    cos_min: float = 0.05
    g: float = 9.81

    def __post_init__(self) -> None:
        if not (math.isfinite(self.k_sz) and self.k_sz != 0.0):
            raise ValueError("k_sz must be a finite non-zero number")
        s = object.__setattr__
        s(self, "omega0", _vec(self.omega0, 4, "omega0"))
        s(self, "A_rm", _vec(self.A_rm, 4, "A_rm"))
        if self.T_r is not None:
            s(self, "T_r", _vec(self.T_r, 4, "T_r"))
        for name, n in (("G1", 4), ("G2", 4), ("G3", 4), ("T1", 4), ("T2", 8)):
            s(self, name, _vec(getattr(self, name), n, name))
        s(self, "Gamma1", _vec(self.Gamma1, 8, "Gamma1", positive=False))
        s(self, "Gamma2", _vec(self.Gamma2, 12, "Gamma2", positive=False))
        if np.any(self.Gamma1 < 0) or np.any(self.Gamma2 < 0):
            raise ValueError("learning rates must be >= 0")
        if self.sigma1 < 0 or self.sigma2 < 0:
            raise ValueError("leakage gains sigma1, sigma2 must be >= 0")

    @property
    def form(self) -> str:
        return "R8" if self.T_r is None else "R12"

    @property
    def n_ref(self) -> int:
        return 8 if self.T_r is None else 12


def mass_matrix(params: QuadrotorParams, k_sz: float) -> np.ndarray:
    """``M = diag(i_x, i_y, i_z, s_T m / k_sz)`` (Theorem 3.3.1, typo C3, spec M4)."""
    return np.diag([params.ix, params.iy, params.iz, params.s_T * params.m / k_sz])


def theta_star(params: QuadrotorParams, k_sz: float) -> tuple[np.ndarray, np.ndarray]:
    """True parameter matrices ``(Theta_1^*, Theta_2^*)`` of docs/ch03-quadrotor.md §4 for the model ``params``.

    ``Theta_1^* = [diag(i_z - i_y, i_x - i_z, i_y - i_x, s_T m kappa_C) | M]`` (4 x 8) and
    ``Theta_2^* = gm^-2 B_mix^-1 T [T^-1 | Pi^T M^-1 | I_4]`` (4 x 12, typo C12).
    """
    p = params
    if p.s_T * k_sz <= 0.0:
        raise ValueError(
            f"k_sz = {k_sz} violates the sign rule s_T k_sz > 0 for convention {p.convention}"
        )
    M = mass_matrix(p, k_sz)
    D = np.diag([p.iz - p.iy, p.ix - p.iz, p.iy - p.ix, p.s_T * p.m * p.kappa_C])
    th1 = np.hstack([D, M])
    T = np.diag(p.T)
    left = np.linalg.inv(p.gm**2 * p.B_mix) @ T
    th2 = left @ np.hstack([np.linalg.inv(T), PI.T @ np.linalg.inv(M), np.eye(4)])
    return th1, th2


def script_b(params: QuadrotorParams) -> np.ndarray:
    """``calB = gm^2 T^-1 B_mix`` of (3.44)."""
    return params.gm**2 * np.diag(1.0 / np.array(params.T)) @ params.B_mix


def j3_inverse(phi: float, theta: float) -> np.ndarray:
    """``J_3^{-1}(eta_2)`` of (3.26)."""
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return np.array(
        [
            [1.0, 0.0, -st, 0.0],
            [0.0, cf, sf * ct, 0.0],
            [0.0, -sf, cf * ct, 0.0],
            [0.0, 0.0, 0.0, 1.0 / (cf * ct)],
        ]
    )


def j3(phi: float, theta: float) -> np.ndarray:
    """``J_3 = blockdiag(J_2(eta_2), c_phi c_theta)`` of (3.26)."""
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    tt = st / ct
    return np.array(
        [
            [1.0, sf * tt, cf * tt, 0.0],
            [0.0, cf, -sf, 0.0],
            [0.0, sf / ct, cf / ct, 0.0],
            [0.0, 0.0, 0.0, cf * ct],
        ]
    )


def j3_inverse_dot(phi: float, theta: float, dphi: float, dtheta: float) -> np.ndarray:
    """``d/dt J_3^{-1}`` along ``(dphi, dtheta)`` (docs/ch03-quadrotor.md §3.3; independent of psi)."""
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    cc = cf * ct
    return np.array(
        [
            [0.0, 0.0, -ct * dtheta, 0.0],
            [0.0, -sf * dphi, cf * ct * dphi - sf * st * dtheta, 0.0],
            [0.0, -cf * dphi, -sf * ct * dphi - cf * st * dtheta, 0.0],
            [0.0, 0.0, 0.0, (sf * ct * dphi + cf * st * dtheta) / (cc * cc)],
        ]
    )


class _Sample:
    """One evaluation of the R12 controller, kept to re-evaluate it at another ``r_s``."""

    __slots__ = ("core", "xrefdd", "phi2", "r_s", "p2", "Q", "H1")

    def __init__(self, core, xrefdd, phi2, r_s, p2) -> None:
        self.core, self.xrefdd, self.phi2, self.r_s, self.p2 = core, xrefdd, phi2, r_s, p2
        self.Q = self.H1 = None


class QuadrotorController:
    """The dynamic controller of Theorem 3.3.1 (spec ch03 §3.8 evaluation order).

    Parameters
    ----------
    design : QuadrotorControllerDesign
    theta1_0, theta2_0 : ndarray
        Initial estimates ``Theta_1(0)`` (4 x 8) and ``Theta_2(0)`` (4 x 12), for example
        :func:`theta_star` of the NOMINAL model the controller believes in.
    """

    def __init__(
        self,
        design: QuadrotorControllerDesign,
        theta1_0: np.ndarray,
        theta2_0: np.ndarray,
    ) -> None:
        self.design = design
        th1 = np.asarray(theta1_0, dtype=float)
        th2 = np.asarray(theta2_0, dtype=float)
        if th1.shape != (4, 8) or th2.shape != (4, 12):
            raise ValueError("Theta_1(0) must be 4 x 8 and Theta_2(0) 4 x 12")
        self.theta1_0 = th1.copy()
        self.theta2_0 = th2.copy()
        d = design
        nr = d.n_ref
        self.n_ref = nr
        self.n_states = nr + 4 + 8 + 32 + 48
        self._S = np.array([1.0, 1.0, 1.0, d.k_sz])
        self._w2 = d.omega0**2
        self._invTr = None if d.T_r is None else 1.0 / d.T_r
        self._invT1 = 1.0 / d.T1
        self._iT1 = self._invT1.tolist()
        self._G1 = d.G1.tolist()
        self._G2 = d.G2.tolist()
        self._invT2 = 1.0 / d.T2
        self.i_chi1 = slice(nr, nr + 4)
        self.i_chi2 = slice(nr + 4, nr + 12)
        self.i_th1 = slice(nr + 12, nr + 44)
        self.i_th2 = slice(nr + 44, nr + 92)

    # ----------------------------------------------------------------- state handling
    def unpack(self, xc: np.ndarray) -> dict[str, np.ndarray]:
        """Named views of the controller state."""
        out = {"x_ref": xc[0:4], "dx_ref": xc[4:8]}
        if self.n_ref == 12:
            out["u_r"] = xc[8:12]
        out["chi1"] = xc[self.i_chi1]
        out["chi2"] = xc[self.i_chi2]
        out["theta1"] = xc[self.i_th1].reshape(4, 8)
        out["theta2"] = xc[self.i_th2].reshape(4, 12)
        return out

    def initial_state(
        self,
        x: np.ndarray,
        x_ref0: np.ndarray,
        dx_ref0: np.ndarray | None = None,
        u_r0: np.ndarray | None = None,
        r_s0: np.ndarray | None = None,
        dr_s0: np.ndarray | None = None,
    ) -> np.ndarray:
        """Controller state at t = 0 with the DSC filters at their targets (docs/ch03-quadrotor.md §3.8).

        ``chi_1(0)`` is set to the right-hand side of (3.27) so that ``alpha_1(0) = 0``; then,
        with that ``chi_1(0)``, ``chi_2(0)`` to the right-hand side of (3.32), so that
        ``alpha_2(0) = 0``.  In R12 ``u_r0`` defaults to ``x_ref0`` (reference at rest); in R8
        ``r_s0`` and ``dr_s0`` are the reference input and its rate at t = 0.
        """
        xc = np.zeros(self.n_states)
        xc[0:4] = x_ref0
        xc[4:8] = 0.0 if dx_ref0 is None else dx_ref0
        if self.n_ref == 12:
            xc[8:12] = x_ref0 if u_r0 is None else u_r0
            rs = xc[8:12] if r_s0 is None else r_s0
        else:
            if r_s0 is None:
                raise ValueError("R8 needs r_s0 (and dr_s0) to initialise the filters")
            rs = r_s0
        drs = np.zeros(4) if dr_s0 is None else dr_s0
        xc[self.i_th1] = self.theta1_0.ravel()
        xc[self.i_th2] = self.theta2_0.ravel()
        sig = self.signals(xc, x, rs, drs)
        xc[self.i_chi1] += sig["alpha1"]
        sig = self.signals(xc, x, rs, drs)
        xc[self.i_chi2] += sig["alpha2"]
        return xc

    # ----------------------------------------------------------------- evaluation
    def _reference(self, xc, rs, drs):
        """Reference derivatives (3.15)-(3.23) (R8) or with the input lag (R12)."""
        xref = xc[0:4]
        xrefd = xc[4:8]
        w2 = self._w2
        A = self.design.A_rm
        if self._invTr is None:
            drive, drive_dot, dur = rs, drs, None
        else:
            drive = xc[8:12]
            dur = (rs - drive) * self._invTr
            drive_dot = dur
        xrefdd = w2 * (drive - xref) - A * xrefd
        xrefddd = w2 * (drive_dot - xrefd) - A * xrefdd
        return xrefdd, xrefddd, dur

    def _core(self, xc: np.ndarray, x: np.ndarray, xrefdd: np.ndarray):
        """Everything of §3.8 steps 1-5 that does not depend on ``dx_r3/dt``.

        Written on Python floats: ``J_3^{-1}``, ``J_3^T`` and ``d/dt J_3^{-1}`` of (3.26) are
        sparse, so their products are spelled out (the matrices themselves are
        :func:`j3_inverse`, :func:`j3`, :func:`j3_inverse_dot`); only the products with the
        4 x 8 and 4 x 12 estimates use numpy.
        """
        d = self.design
        ksz = d.k_sz
        X = x.tolist()
        phi, th, psi = X[3], X[4], X[5]
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct = math.sin(th), math.cos(th)
        cc = cf * ct
        if abs(cc) < d.cos_min:
            raise SingularAttitude(float("nan"), f"|cos(phi) cos(theta)| = {abs(cc):.3g}")
        tt = st / ct
        sct = sf * ct
        u, v, w, p, q, r = X[6], X[7], X[8], X[9], X[10], X[11]
        R = xc[0:8].tolist()
        Y = xrefdd.tolist()
        # (3.24): scaled reference signals, outputs and position error (S = diag(1,1,1,k_sz))
        r20, r21, r22, r23 = R[4], R[5], R[6], ksz * R[7]
        r30, r31, r32, r33 = Y[0], Y[1], Y[2], ksz * Y[3]
        e0, e1, e2, e3 = R[0] - phi, R[1] - th, R[2] - psi, ksz * (R[3] - X[2])
        # Euler rates (3.7) for d/dt J_3^{-1}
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
        # (3.27), (3.34) (C4: no transpose): first filter target and error
        G1, G2 = self._G1, self._G2
        g0, g1_, g2_ = G1[0] * e0, G1[1] * e1, G1[2] * e2
        g3 = G1[3] * e3 + ksz * (u * st - v * sct)
        C1 = xc[self.i_chi1].tolist()
        a10 = g0 - st * g2_ + 0.5 * jt0 - C1[0]
        a11 = cf * g1_ + sct * g2_ + 0.5 * jt1 - C1[1]
        a12 = -sf * g1_ + cc * g2_ + 0.5 * jt2 - C1[2]
        a13 = g3 / cc + 0.5 * jt3 - C1[3]
        # (3.25): velocity error e_v = J_3^{-1} x_r2 + chi_1 - nu_s
        ev0 = r20 - st * r22 + C1[0] - p
        ev1 = cf * r21 + sct * r22 + C1[1] - q
        ev2 = -sf * r21 + cc * r22 + C1[2] - r
        ev3 = r23 / cc + C1[3] - ksz * w
        # (3.33), (3.32), (3.35) (C1: J_3^T e_p): second filter target
        iT1 = self._iT1
        fev = [
            q * r,
            p * r,
            p * q,
            p * v - q * u,
            m03 * r22 + a10 * iT1[0] + jt0 + G2[0] * ev0,
            m12 * r21 + m13 * r22 + a11 * iT1[1] + jt1 + G2[1] * ev1,
            m22 * r21 + m23 * r22 + a12 * iT1[2] + jt2 + G2[2] * ev2,
            m33 * r23 - ksz * d.g * cc + a13 * iT1[3] + jt3 + G2[3] * ev3,
        ]
        chi2 = xc[self.i_chi2]
        a2 = np.array(fev) - chi2
        # (3.31): phi_1 = chi_2 + [0; J_3^{-1} x_r3]
        phi1 = chi2 + np.array(
            [
                0.0,
                0.0,
                0.0,
                0.0,
                r30 - st * r32,
                cf * r31 + sct * r32,
                -sf * r31 + cc * r32,
                r33 / cc,
            ]
        )
        th1 = xc[self.i_th1].reshape(4, 8)
        th1phi1 = th1 @ phi1
        ev = np.array([ev0, ev1, ev2, ev3])
        # (3.28) (C9, C11): actuator error
        etau = th1phi1[_PIT] - x[12:16]
        # (3.30): first adaptive law
        gphi1 = phi1 * d.Gamma1
        dth1 = np.outer(ev, gphi1)
        # d/dt(Theta_1) phi_1, without forming the product of the 4 x 8 rate with phi_1
        dth1phi1 = ev * float(gphi1 @ phi1)
        if d.sigma1:
            lk = d.sigma1 * float(ev @ ev)
            dth1 -= lk * th1
            dth1phi1 -= lk * th1phi1
        # d/dt J_3^{-1} x_r3 (state-only part of d/dt (J_3^{-1} x_r3))
        w0 = [m03 * r32, m12 * r31 + m13 * r32, m22 * r31 + m23 * r32, m33 * r33]
        a1 = np.array([a10, a11, a12, a13])
        trig = (sf, cf, st, ct)
        ep = np.array([e0, e1, e2, e3])
        return ep, ev, a1, a2, phi1, etau, th1, dth1, dth1phi1, w0, trig

    def _finish(self, xc, x, core, xrefddd, rates: bool = True):
        """§3.8 step 6: ``phibar_2`` (3.38), ``phi_2`` (3.37), ``p2`` (3.36), ``dTheta_2`` (3.39)."""
        d = self.design
        ep, ev, a1, a2, phi1, etau, th1, dth1, dth1phi1, w0, trig = core
        sf, cf, st, ct = trig
        cc = cf * ct
        ksz = d.k_sz
        Z = xrefddd.tolist()
        z0, z1, z2, z3 = Z[0], Z[1], Z[2], ksz * Z[3]
        # C5, C6, C7, C10: d/dt (Theta_1 phi_1) = dTheta_1 phi_1 + Theta_1 [T_2^-1 alpha_2 +
        # [0; d/dt J_3^-1 x_r3 + J_3^-1 dx_r3/dt]]  (one 4 x 8 product)
        vec = a2 * self._invT2
        vec[4:8] += (
            w0[0] + z0 - st * z2,
            w0[1] + cf * z1 + sf * ct * z2,
            w0[2] - sf * z1 + cc * z2,
            w0[3] + z3 / cc,
        )
        inner = dth1phi1 + th1 @ vec
        phi2 = np.empty(12)
        phi2[0:4] = x[12:16]
        phi2[4:8] = ev
        phi2[8:12] = inner[_PIT] + d.G3 * etau
        th2 = xc[self.i_th2].reshape(4, 12)
        p2 = LAMBDA @ (th2 @ phi2)
        if not rates:
            return p2, phi2, None
        dth2 = np.outer(etau, phi2 * d.Gamma2)
        if d.sigma2:
            dth2 -= (d.sigma2 * float(etau @ etau)) * th2
        return p2, phi2, dth2

    def evaluate(
        self,
        xc: np.ndarray,
        x: np.ndarray,
        r_s: np.ndarray,
        dr_s: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Controller rate and command: ``(dxc/dt, p2)`` for plant state ``x`` (16,).

        ``r_s`` is the reference input; in R8 ``dr_s`` (its rate) is also needed (docs/ch03-quadrotor.md §2.2).
        """
        xrefdd, xrefddd, dur = self._reference(xc, r_s, dr_s)
        core = self._core(xc, x, xrefdd)
        p2, _phi2, dth2 = self._finish(xc, x, core, xrefddd)
        return self._pack(xc, core, xrefdd, dur, dth2), p2

    def _pack(self, xc, core, xrefdd, dur, dth2):
        parts = [xc[4:8], xrefdd]
        if dur is not None:
            parts.append(dur)
        parts += [core[2] * self._invT1, core[3] * self._invT2, core[7].ravel(), dth2.ravel()]
        return np.concatenate(parts)

    def evaluate_cached(
        self, xc: np.ndarray, x: np.ndarray, r_s: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, _Sample]:
        """R12: :meth:`evaluate` that also returns what :meth:`affine_map` and
        :meth:`evaluate_with` need to re-evaluate the same sample at another ``r_s``."""
        if self._invTr is None:
            raise ValueError("the affine command map needs the R12 reference form (T_r given)")
        xrefdd, xrefddd, dur = self._reference(xc, r_s, None)
        core = self._core(xc, x, xrefdd)
        p2, phi2, dth2 = self._finish(xc, x, core, xrefddd)
        return self._pack(xc, core, xrefdd, dur, dth2), p2, _Sample(core, xrefdd, phi2, r_s, p2)

    def affine_map(self, xc: np.ndarray, sample: _Sample) -> tuple[np.ndarray, np.ndarray]:
        """``(h0, H1)`` with ``p2 = h0 + H1 r_s`` at this sample (docs/ch03-quadrotor.md §3.10, R12).

        In R12 the reference input enters the command only through ``dx_r3/dt`` in
        ``phibar_2`` (3.38), so ``phi_2 = phi_2^0 + [0; 0; Q r_s]`` with
        ``Q = Pi^T Theta_12 J_3^{-1} S omega_0^2 T_r^{-1}`` and ``H1 = Lambda Theta_2^{(3)} Q``.
        """
        if sample.H1 is None:
            core = sample.core
            sf, cf, st, ct = core[10]
            J3i = np.array(
                [
                    [1.0, 0.0, -st, 0.0],
                    [0.0, cf, sf * ct, 0.0],
                    [0.0, -sf, cf * ct, 0.0],
                    [0.0, 0.0, 0.0, 1.0 / (cf * ct)],
                ]
            )
            th2c = xc[self.i_th2].reshape(4, 12)[:, 8:12]
            Q = (core[6][:, 4:8] @ J3i)[_PIT] * (self._S * self._w2 * self._invTr)
            sample.Q = Q
            sample.H1 = LAMBDA @ (th2c @ Q)
        return sample.p2 - sample.H1 @ sample.r_s, sample.H1

    def command_map(self, xc: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, _Sample]:
        """R12 only: ``(h0, H1, sample)`` with ``p2 = h0 + H1 r_s`` (docs/ch03-quadrotor.md §3.10)."""
        _dxc, _p2, sample = self.evaluate_cached(xc, x, np.zeros(4))
        h0, H1 = self.affine_map(xc, sample)
        return h0, H1, sample

    def evaluate_with(self, xc, x, r_s, sample: _Sample) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`evaluate` (R12) at ``r_s`` from a ``sample`` of the same state."""
        d = self.design
        _h0, H1 = self.affine_map(xc, sample)
        dr = r_s - sample.r_s
        core = sample.core
        dur = (r_s - xc[8:12]) * self._invTr
        phi2 = sample.phi2.copy()
        phi2[8:12] += sample.Q @ dr
        etau = core[5]
        dth2 = np.outer(etau, phi2 * d.Gamma2)
        if d.sigma2:
            dth2 -= (d.sigma2 * float(etau @ etau)) * xc[self.i_th2].reshape(4, 12)
        return self._pack(xc, core, sample.xrefdd, dur, dth2), sample.p2 + H1 @ dr

    def signals(
        self, xc: np.ndarray, x: np.ndarray, r_s: np.ndarray, dr_s: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """All intermediate signals of §3.8 (for tests, plots and the identities (3.42)-(3.44))."""
        xrefdd, xrefddd, dur = self._reference(xc, r_s, dr_s)
        core = self._core(xc, x, xrefdd)
        p2, phi2, dth2 = self._finish(xc, x, core, xrefddd)
        ep, ev, a1, a2, phi1, etau, th1 = core[:7]
        return {
            "e_p": ep,
            "e_v": ev,
            "e_tau": etau,
            "alpha1": a1,
            "alpha2": a2,
            "phi1": phi1,
            "phi2": phi2,
            "p2": p2,
            "theta1": th1,
            "theta2": xc[self.i_th2].reshape(4, 12),
            "x_ref_dd": xrefdd,
            "x_ref_ddd": xrefddd,
        }


def reference_input(
    design: QuadrotorControllerDesign,
    xd: np.ndarray,
    dxd: np.ndarray,
    ddxd: np.ndarray,
    dddxd: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``(r_s, dr_s/dt)`` of (3.21) for a C^3 desired trajectory ``x_d = [phi, theta, psi, z]_d``.

    ``r_s = omega_0^-2 (x_d'' + A_rm x_d' + omega_0^2 x_d)``, which makes the R8 reference error
    obey ``d/dt [x_ref - x_d; x_ref' - x_d'] = A_r [...]`` (3.22), independently of the plant.
    """
    w2 = design.omega0**2
    A = design.A_rm
    rs = xd + (ddxd + A * dxd) / w2
    drs = dxd + (dddxd + A * ddxd) / w2
    return rs, drs
