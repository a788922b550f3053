"""The quadrotor of Chapter 3, Section 3.2: 12 rigid-body states plus 4 actuator states.

State layout (16, float64)::

    x[0:3]   eta1 = [x_N, y_E, z]        NED position, z down (3.1)
    x[3:6]   eta2 = [phi, theta, psi]    Z-Y-X Euler angles (3.2)
    x[6:9]   nu1  = [u, v, w]            body velocities (3.3)
    x[9:12]  nu2  = [p, q, r]            body rates (3.3)
    x[12:16] taubar = [f_z, tau_phi, tau_theta, tau_psi]   actuator output (3.12)

Kinematics (3.4)-(3.7), dynamics (3.8)-(3.11) and the first-order actuator/mixer
(3.12)-(3.13), driven by ``p2`` (the squared PWM commands of the four motors).

Two conventions (spec ch03 §1.5) are selectable:

- ``"L"`` (literal, reproduces the dissertation): ``kappa_C = 1/m`` on the transport term
  ``C_1 nu_1`` as printed in (3.8) (reading M1), and ``+f_z/m`` in ``dw/dt`` (M3), so level
  hover needs ``p2 = -0.073575`` per motor with the example data.
- ``"P"`` (physical, used for flight): ``kappa_C = 1`` and thrust along ``-z_b``
  (``-f_z/m``), so ``p2 >= 0`` at hover.

The arguments of ``C_1`` and ``C_2`` are the body rates ``nu_2`` (typo C13/M2 of the spec).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

#: The mixer matrix Lambda of (3.12); ``p2 = Lambda v`` for the virtual command ``v``.
LAMBDA = 0.25 * np.array(
    [[1.0, 0.0, 2.0, 1.0], [1.0, -2.0, 0.0, -1.0], [1.0, 0.0, -2.0, 1.0], [1.0, 2.0, 0.0, -1.0]]
)
#: Its inverse (the columns of 4 Lambda are orthogonal), docs/ch03-quadrotor.md §1.4.
LAMBDA_INV = np.array(
    [[1.0, 1.0, 1.0, 1.0], [0.0, -1.0, 0.0, 1.0], [1.0, 0.0, -1.0, 0.0], [1.0, -1.0, 1.0, -1.0]]
)

N_STATES = 16
CONVENTIONS = ("L", "P")


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical data of the vehicle (Section 3.4 defaults) and the model convention.

    Attributes
    ----------
    m, ix, iy, iz : float
        Mass [kg] and principal inertias [kg m^2].
    gm, l, k, d : float
        Motor (PWM) gain, arm length [m], thrust and drag-torque coefficients; the mixer gain is
        ``B_mix = diag(k, l k, l k, d)`` (3.13).
    g : float
        Gravity [m/s^2] (not the motor gain ``gm``).
    T : tuple of 4 floats
        Actuator time constants [s] (3.12).
    convention : {"L", "P"}
        Model convention of docs/ch03-quadrotor.md §1.5.
    """

    m: float = 6.0
    ix: float = 5.0
    iy: float = 5.0
    iz: float = 1.0
    gm: float = 10.0
    l: float = 0.25
    k: float = 2.0
    d: float = 0.1
    g: float = 9.81
    T: tuple = (0.01, 0.01, 0.01, 0.01)
    convention: str = "L"

    def __post_init__(self) -> None:
        if self.convention not in CONVENTIONS:
            raise ValueError(f"convention must be 'L' or 'P', got {self.convention!r}")
        for name in ("m", "ix", "iy", "iz", "gm", "l", "k", "d", "g"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"quadrotor parameter {name} must be positive, got {val!r}")
        T = tuple(float(v) for v in self.T)
        if len(T) != 4 or not all(math.isfinite(v) and v > 0.0 for v in T):
            raise ValueError(f"T must be 4 positive time constants, got {self.T!r}")
        object.__setattr__(self, "T", T)

    @property
    def kappa_C(self) -> float:
        """Factor on the transport term ``nu_1 x nu_2``: ``1/m`` (L, reading M1) or 1 (P)."""
        return 1.0 / self.m if self.convention == "L" else 1.0

    @property
    def s_T(self) -> float:
        """Sign of ``f_z/m`` in ``dw/dt``: +1 (L, as printed) or -1 (P, thrust up)."""
        return 1.0 if self.convention == "L" else -1.0

    @property
    def B_mix(self) -> np.ndarray:
        """``diag(k, l k, l k, d)`` of (3.13)."""
        return np.diag([self.k, self.l * self.k, self.l * self.k, self.d])

    @property
    def inertia(self) -> np.ndarray:
        return np.array([self.ix, self.iy, self.iz])


def perturbed(
    params: QuadrotorParams, mass: float = 1.3, inertia: float = 0.8, **other: float
) -> QuadrotorParams:
    """A copy with the mass scaled by ``mass`` and every inertia by ``inertia``.

    Further keyword arguments scale the named scalar parameters (``k=0.9`` for a 10 % weaker
    thrust coefficient); the default is the robustness case of issue 3 (+30 % mass, -20 %
    inertia).
    """
    changes = {
        "m": params.m * mass,
        "ix": params.ix * inertia,
        "iy": params.iy * inertia,
        "iz": params.iz * inertia,
    }
    for name, factor in other.items():
        if name == "T":
            changes["T"] = tuple(v * factor for v in params.T)
            continue
        if not hasattr(params, name) or name == "convention":
            raise ValueError(f"unknown quadrotor parameter {name!r}")
        changes[name] = getattr(params, name) * factor
    return replace(params, **changes)


def J1(eta2: np.ndarray) -> np.ndarray:
    """Body-to-NED rotation of (3.6) (Z-Y-X Euler angles)."""
    sf, cf = math.sin(eta2[0]), math.cos(eta2[0])
    st, ct = math.sin(eta2[1]), math.cos(eta2[1])
    sp, cp = math.sin(eta2[2]), math.cos(eta2[2])
    return np.array(
        [
            [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
            [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
            [-st, sf * ct, cf * ct],
        ]
    )


def J2(eta2: np.ndarray) -> np.ndarray:
    """Body-rate to Euler-rate map of (3.7); singular at ``cos(theta) = 0``."""
    sf, cf = math.sin(eta2[0]), math.cos(eta2[0])
    st, ct = math.sin(eta2[1]), math.cos(eta2[1])
    tt = st / ct
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def ned_velocity(x: np.ndarray) -> np.ndarray:
    """``d eta1/dt = J1(eta2) nu1`` (3.4)."""
    return J1(x[3:6]) @ x[6:9]


def actuator_steady_state(params: QuadrotorParams, p2: np.ndarray) -> np.ndarray:
    """``taubar`` at rest for a constant command: ``gm^2 B_mix Lambda^{-1} p2`` (3.12)."""
    return params.gm**2 * (params.B_mix @ (LAMBDA_INV @ np.asarray(p2, dtype=float)))


def hover_p2(params: QuadrotorParams) -> np.ndarray:
    """PWM^2 of level hover at rest (docs/ch03-quadrotor.md §1.6): ``f_z / (4 gm^2 k)`` per motor, ``f_z = -s_T m g``.

    With the example data this is -0.073575 (L) or +0.073575 (P) per motor.
    """
    fz = -params.s_T * params.m * params.g
    v = np.array([fz / (params.gm**2 * params.k), 0.0, 0.0, 0.0])
    return LAMBDA @ v


def hover_state(params: QuadrotorParams, position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
    """Level hover at rest at ``position`` with the actuators at the hover thrust."""
    x = np.zeros(N_STATES)
    x[0:3] = position
    x[5] = yaw
    x[12] = -params.s_T * params.m * params.g
    return x


@dataclass(frozen=True)
class Quadrotor:
    """The 16-state plant of Section 3.2 with its TRUE parameters (never shown to a controller).

    ``derivative(t, x, p2)`` is the right-hand side (3.4)-(3.13).
    """

    params: QuadrotorParams = field(default_factory=QuadrotorParams)

    n_states = N_STATES
    n_inputs = 4

    def __post_init__(self) -> None:
        p = self.params
        gm2 = p.gm**2
        # taubar_ss = gm^2 B_mix Lambda^{-1} p2, pre-multiplied by T^{-1}.
        A_in = np.diag(1.0 / np.array(p.T)) @ (gm2 * p.B_mix @ LAMBDA_INV)
        object.__setattr__(self, "_A_in", A_in)
        object.__setattr__(self, "_invT", 1.0 / np.array(p.T))

    def derivative(self, t: float, x: np.ndarray, p2: np.ndarray) -> np.ndarray:
        """``dx/dt`` of (3.4)-(3.13) for the squared-PWM command ``p2`` (4,)."""
        p = self.params
        sf, cf = math.sin(x[3]), math.cos(x[3])
        st, ct = math.sin(x[4]), math.cos(x[4])
        sp, cp = math.sin(x[5]), math.cos(x[5])
        u, v, w, pr, qr, rr = x[6], x[7], x[8], x[9], x[10], x[11]
        fz, tf, tt, tp = x[12], x[13], x[14], x[15]
        kc = p.kappa_C
        g = p.g
        dx = np.empty(N_STATES)
        # (3.4)-(3.6): eta1' = J1 nu1
        dx[0] = ct * cp * u + (sf * st * cp - cf * sp) * v + (cf * st * cp + sf * sp) * w
        dx[1] = ct * sp * u + (sf * st * sp + cf * cp) * v + (cf * st * sp - sf * cp) * w
        dx[2] = -st * u + sf * ct * v + cf * ct * w
        # (3.7): eta2' = J2 nu2
        tth = st / ct
        dx[3] = pr + (sf * qr + cf * rr) * tth
        dx[4] = cf * qr - sf * rr
        dx[5] = (sf * qr + cf * rr) / ct
        # (3.8)-(3.11), parametrised by kappa_C and s_T (docs/ch03-quadrotor.md §1.3)
        dx[6] = kc * (rr * v - qr * w) - g * st
        dx[7] = kc * (pr * w - rr * u) + g * ct * sf
        dx[8] = kc * (qr * u - pr * v) + g * ct * cf + p.s_T * fz / p.m
        dx[9] = ((p.iy - p.iz) * qr * rr + tf) / p.ix
        dx[10] = ((p.iz - p.ix) * pr * rr + tt) / p.iy
        dx[11] = ((p.ix - p.iy) * pr * qr + tp) / p.iz
        # (3.12): T taubar' = -taubar + gm^2 B_mix Lambda^{-1} p2
        dx[12:16] = self._A_in @ p2 - self._invT * x[12:16]
        return dx

    def step_held(self, x: np.ndarray, p2: np.ndarray, h: float) -> np.ndarray:
        """One RK4 step of size ``h`` with the command ``p2`` held (zero-order hold).

        Same arithmetic as :meth:`derivative` in :func:`refswarm.dynamics.integrate.rk4_step`, written
        on Python floats (the input term ``T^-1 gm^2 B_mix Lambda^-1 p2`` is formed once):
        about 4x faster than four calls of :meth:`derivative` for this 16-state model.
        """
        b = (self._A_in @ p2).tolist()
        invT = self._invT.tolist()
        p = self.params
        c = (p.kappa_C, p.g, p.s_T / p.m, (p.iy - p.iz) / p.ix, 1.0 / p.ix)
        c += ((p.iz - p.ix) / p.iy, 1.0 / p.iy, (p.ix - p.iy) / p.iz, 1.0 / p.iz)
        x0 = x.tolist()
        k1 = _rates(x0, b, invT, c)
        hh = 0.5 * h
        k2 = _rates([a + hh * k for a, k in zip(x0, k1, strict=True)], b, invT, c)
        k3 = _rates([a + hh * k for a, k in zip(x0, k2, strict=True)], b, invT, c)
        k4 = _rates([a + h * k for a, k in zip(x0, k3, strict=True)], b, invT, c)
        h6 = h / 6.0
        return np.array(
            [
                a + h6 * (q1 + 2.0 * q2 + 2.0 * q3 + q4)
                for a, q1, q2, q3, q4 in zip(x0, k1, k2, k3, k4, strict=True)
            ]
        )


def _rates(x: list, b: list, invT: list, c: tuple) -> list:
    """(3.4)-(3.13) on Python floats; ``b`` is the input term, ``c`` packed constants."""
    kc, g, sTm, a1, b1, a2, b2, a3, b3 = c
    sf, cf = math.sin(x[3]), math.cos(x[3])
    st, ct = math.sin(x[4]), math.cos(x[4])
    sp, cp = math.sin(x[5]), math.cos(x[5])
    u, v, w, pr, qr, rr = x[6], x[7], x[8], x[9], x[10], x[11]
    tth = st / ct
    sfst = sf * st
    cfst = cf * st
    qs_rc = sf * qr + cf * rr
    return [
        ct * cp * u + (sfst * cp - cf * sp) * v + (cfst * cp + sf * sp) * w,
        ct * sp * u + (sfst * sp + cf * cp) * v + (cfst * sp - sf * cp) * w,
        -st * u + sf * ct * v + cf * ct * w,
        pr + qs_rc * tth,
        cf * qr - sf * rr,
        qs_rc / ct,
        kc * (rr * v - qr * w) - g * st,
        kc * (pr * w - rr * u) + g * ct * sf,
        kc * (qr * u - pr * v) + g * ct * cf + sTm * x[12],
        a1 * qr * rr + b1 * x[13],
        a2 * pr * rr + b2 * x[14],
        a3 * pr * qr + b3 * x[15],
        b[0] - invT[0] * x[12],
        b[1] - invT[1] * x[13],
        b[2] - invT[2] * x[14],
        b[3] - invT[3] * x[15],
    ]
