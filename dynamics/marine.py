"""The 3-DOF surge-sway-yaw marine vehicle of Chapters 4-6.

Kinematics (4.1)-(4.4): ``eta = [x, y, psi]`` (North, East, heading), ``nu = [u, v, r]``
(surge, sway, yaw rate), ``d eta/dt = J(psi) nu``.  Dynamics (4.5) with the underactuated
vehicle of Chapter 5, (5.1)-(5.3)::

    M dnu/dt + C(nu) nu + D(nu) nu = B tau,   B = [[1, 0], [0, -1/l], [0, 1]]

``tau1`` is the surge force, ``tau2`` the rudder's yaw moment whose side force is ``-tau2/l``.
Linear-in-parameters form (5.4)-(5.6): ``dnu/dt = Theta1* phi1(nu) + Theta2* tau``.

SQUID-2 values (5.30)-(5.31).  The length ``l`` is a parameter: the dissertation prints
``l = 0.5`` but its a_s = 0.1964 and "a = 0.2 > a_s" of Section 6.4 hold only for ``l = 1``
(spec AMB-2), so ``l = 1`` is the reproduction default and ``l = 0.5`` the "as printed" option.

The zero dynamics of Section 5.3, (5.21)-(5.23) with the sign fix of (5.22) (AMB-9), and their
Jacobian at the straight-line equilibrium, corrected (AMB-10) and as printed (5.27)-(5.29).

Plant state layout (6, float64): ``[x, y, psi, u, v, r]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from operator import mul

import numpy as np

S = np.array([[0.0, 1.0], [-1.0, 0.0]])  # (5.15)


@dataclass(frozen=True)
class MarineParams:
    """Inertia (with added mass), damping and rudder arm of the vehicle (5.1)-(5.3)."""

    m1: float = 53.1748
    m2: float = 87.4858
    m23: float = 12.254
    m3: float = 7.3346
    dl1: float = 6.855
    dq1: float = 8.246
    dl2: float = 25.094
    dq2: float = 48.329
    dl23: float = 10.668
    dq23: float = 14.649
    dl3: float = 4.002
    dq3: float = 7.331
    l: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"marine parameter {f.name} must be a finite number, got {v!r}")
        if self.l <= 0.0:
            raise ValueError(f"marine parameter l must be positive, got {self.l!r}")
        if self.m2 * self.m3 - self.m23**2 <= 0.0 or self.m1 <= 0.0:
            raise ValueError("marine inertia matrix M must be positive definite")

    @property
    def m4(self) -> float:
        """``m4 = l m2 + m23`` (Chapter 5)."""
        return self.l * self.m2 + self.m23

    @property
    def m5(self) -> float:
        """``m5 = m3 + l m23`` (Chapter 5)."""
        return self.m3 + self.l * self.m23

    @property
    def a_s(self) -> float:
        """The singular offset ``a_s = m5/m4`` of Section 5.3 (0.1964 for l = 1)."""
        return self.m5 / self.m4


def squid2(l: float = 1.0) -> MarineParams:  # noqa: E741 - the dissertation's symbol
    """SQUID-2 parameters (5.30)-(5.31) with rudder arm ``l`` (1 reproduces a_s, AMB-2)."""
    return MarineParams(l=l)


def perturbed(params: MarineParams, rel: float = 0.2, seed: int = 0) -> MarineParams:
    """A copy with every mass and damping parameter scaled by an independent factor in
    ``[1 - rel, 1 + rel]`` (seeded, deterministic); ``l`` is kept.  The true vehicle of a
    robustness run, as opposed to the nominal values a controller may know."""
    if not 0.0 <= rel < 1.0:
        raise ValueError(f"relative perturbation must be in [0, 1), got {rel!r}")
    rng = np.random.default_rng(seed)
    names = [f.name for f in fields(params) if f.name != "l"]
    factors = 1.0 + rel * (2.0 * rng.random(len(names)) - 1.0)
    return replace(
        params, **{n: getattr(params, n) * float(k) for n, k in zip(names, factors, strict=False)}
    )


def mass_matrix(p: MarineParams) -> np.ndarray:
    """M of (5.1)."""
    return np.array([[p.m1, 0.0, 0.0], [0.0, p.m2, p.m23], [0.0, p.m23, p.m3]])


def input_matrix(p: MarineParams) -> np.ndarray:
    """B of (5.3)."""
    return np.array([[1.0, 0.0], [0.0, -1.0 / p.l], [0.0, 1.0]])


def damping(p: MarineParams, nu: np.ndarray) -> np.ndarray:
    """D(nu) of (5.1)."""
    u, v, r = nu
    return np.array(
        [
            [p.dl1 + p.dq1 * abs(u), 0.0, 0.0],
            [0.0, p.dl2 + p.dq2 * abs(v), p.dl23 + p.dq23 * abs(r)],
            [0.0, p.dl23 + p.dq23 * abs(v), p.dl3 + p.dq3 * abs(r)],
        ]
    )


def coriolis(p: MarineParams, nu: np.ndarray) -> np.ndarray:
    """C(nu) of (5.2) (skew-symmetric)."""
    u, v, r = nu
    c = p.m2 * v + p.m23 * r
    return np.array([[0.0, 0.0, -c], [0.0, 0.0, p.m1 * u], [c, -p.m1 * u, 0.0]])


def phi1(nu) -> np.ndarray:
    """The regressor ``phi1(nu)`` of (5.6), shape (10,)."""
    u, v, r = nu
    return np.array([u, v, r, abs(u) * u, abs(v) * v, abs(r) * r, u * v, u * r, v * r, r * r])


def phi1_list(u: float, v: float, r: float) -> list[float]:
    """:func:`phi1` as a Python list (the fast path of the closed loops)."""
    return [u, v, r, abs(u) * u, abs(v) * v, abs(r) * r, u * v, u * r, v * r, r * r]


def l_matrix(p: MarineParams) -> np.ndarray:
    """L of (5.5), ``L phi1(nu) = (C(nu) + D(nu)) nu``; row 3 entries 7-8 are (m2 - m1), m23."""
    return np.array(
        [
            [p.dl1, 0, 0, p.dq1, 0, 0, 0, 0, -p.m2, -p.m23],
            [0, p.dl2, p.dl23, 0, p.dq2, p.dq23, 0, p.m1, 0, 0],
            [0, p.dl23, p.dl3, 0, p.dq23, p.dq3, p.m2 - p.m1, p.m23, 0, 0],
        ],
        dtype=float,
    )


def theta1_star(p: MarineParams) -> np.ndarray:
    """``Theta1* = -M^{-1} L`` (5.5), shape (3, 10), independent of l."""
    return -np.linalg.solve(mass_matrix(p), l_matrix(p))


def theta2v_star(p: MarineParams) -> np.ndarray:
    """``[theta21*, theta22*, theta23*]`` of (5.6): the non-zero entries of ``M^{-1} B``."""
    delta = p.m2 * p.m3 - p.m23**2
    return np.array([1.0 / p.m1, -(p.m3 / p.l + p.m23) / delta, (p.m2 + p.m23 / p.l) / delta])


def theta2_star(p: MarineParams) -> np.ndarray:
    """``Theta2* = M^{-1} B`` (5.6), shape (3, 2)."""
    t = theta2v_star(p)
    return np.array([[t[0], 0.0], [0.0, t[1]], [0.0, t[2]]])


class MarineVehicle:
    """The true plant (4.3)-(4.5): ``derivative(x, tau) -> dx`` for ``x = [eta, nu]``.

    The parameters held here are the *true* ones; a controller receives its own (nominal or
    none) separately, so model error is explicit.
    """

    def __init__(self, params: MarineParams) -> None:
        self.params = params
        self._th1 = theta1_star(params).tolist()
        self._th2 = theta2v_star(params).tolist()

    def nu_dot(self, u: float, v: float, r: float, tau1: float, tau2: float) -> tuple:
        """``dnu/dt = Theta1* phi1(nu) + Theta2* tau`` (5.4), as three floats."""
        ph = phi1_list(u, v, r)
        a, b, c = self._th1
        t = self._th2
        du = sum(map(mul, a, ph)) + t[0] * tau1
        dv = sum(map(mul, b, ph)) + t[1] * tau2
        dr = sum(map(mul, c, ph)) + t[2] * tau2
        return du, dv, dr

    def derivative(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``[J(psi) nu, dnu/dt]`` (4.3), (5.4)."""
        _, _, psi, u, v, r = (float(z) for z in x)
        c, s = math.cos(psi), math.sin(psi)
        du, dv, dr = self.nu_dot(u, v, r, float(tau[0]), float(tau[1]))
        return np.array([c * u - s * v, s * u + c * v, r, du, dv, dr])


# --- Section 5.3: internal (zero) dynamics ---------------------------------------------


def zero_dynamics(p: MarineParams, a: float, sig: np.ndarray, xr2: np.ndarray) -> np.ndarray:
    """``[d varsigma1/dt, d varsigma2/dt]`` on the zero-dynamics manifold (5.21)-(5.23).

    (5.22) is used with its leading minus sign restored (AMB-9):
    ``d varsigma2/dt = -[l 1](D0 + C0)[v r]^T``.
    """
    s1, s2 = float(sig[0]), float(sig[1])
    c, s = math.cos(s1), math.sin(s1)
    u1 = xr2[0] * c + xr2[1] * s
    u2 = -xr2[0] * s + xr2[1] * c
    den = p.m5 - a * p.m4
    r = (s2 - p.m4 * u2) / den
    u = u1
    v = u2 - a * r
    d0 = np.array(
        [
            [p.dl2 + p.dq2 * abs(v), p.dl23 + p.dq23 * abs(r)],
            [p.dl23 + p.dq23 * abs(v), p.dl3 + p.dq3 * abs(r)],
        ]
    )
    c0 = u * np.array([[0.0, p.m1], [p.m2 - p.m1, p.m23]])
    ds1 = (s2 + p.m4 * (s * xr2[0] - c * xr2[1])) / den
    ds2 = -np.array([p.l, 1.0]) @ ((d0 + c0) @ np.array([v, r]))
    return np.array([ds1, ds2])


def zero_dynamics_jacobian(p: MarineParams, a: float, ue: float = 1.0) -> np.ndarray:
    """Corrected Jacobian of (5.21)-(5.22) at the straight-line equilibrium (docs/ch05-06-marine.md §5.4).

    ``p = l dl2 + dl23 + ue (m2 - m1)``, ``q = l dl23 + dl3 + ue (l m1 + m23)``,
    ``delta = m5 - a m4``; (5.28)-(5.29) as printed are minus the second row, with
    ``l dl3 + dl23`` in place of ``l dl23 + dl3`` (AMB-10).
    """
    pp = p.l * p.dl2 + p.dl23 + ue * (p.m2 - p.m1)
    qq = p.l * p.dl23 + p.dl3 + ue * (p.l * p.m1 + p.m23)
    d = p.m5 - a * p.m4
    return np.array(
        [[p.m4 * ue / d, 1.0 / d], [ue * (p.m5 * pp - p.m4 * qq) / d, (a * pp - qq) / d]]
    )


def zero_dynamics_jacobian_printed(p: MarineParams, a: float, ue: float = 1.0) -> np.ndarray:
    """The Jacobian as printed in (5.27)-(5.29) (the "as printed" mode of Figure 5.1)."""
    pp = p.l * p.dl2 + p.dl23 + ue * (p.m2 - p.m1)
    qq = p.l * p.dl3 + p.dl23 + ue * (p.l * p.m1 + p.m23)
    d = p.m5 - a * p.m4
    return np.array(
        [[p.m4 * ue / d, 1.0 / d], [-ue * (p.m5 * pp - p.m4 * qq) / d, -(a * pp - qq) / d]]
    )


class FullyActuatedVehicle:
    """The same hull with ``B = I3`` (surge, sway and yaw all actuated), the setting of
    Remark 4.3.5 / example (4.36) for the Chapter 4 neural MRAC:
    ``dnu/dt = M^{-1}(tau - (C(nu) + D(nu)) nu)`` = (4.6) with ``g = 0``."""

    def __init__(self, params: MarineParams) -> None:
        self.params = params
        self._minv = np.linalg.inv(mass_matrix(params))
        self._l = l_matrix(params)

    def derivative(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        psi = float(x[2])
        nu = np.asarray(x[3:6], dtype=float)
        c, s = math.cos(psi), math.sin(psi)
        deta = np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]])
        dnu = self._minv @ (np.asarray(tau, float) - self._l @ phi1(nu))
        return np.concatenate([deta, dnu])
