"""Position outer loop for the quadrotor (spec ch03 §6, an EXTENSION: not in the dissertation).

Chapter 3 controls roll, pitch, yaw and altitude only.  This cascade turns a desired NED
position, velocity and acceleration (what a team reference or a MAVLink position target
provides) into roll and pitch targets for the inner Theorem 3.3.1 controller, using the
translational model ``d^2 eta_1/dt^2 = g e_3 - f J_1(eta_2) e_3`` (docs/ch03-quadrotor.md §6, exact in
convention P) with the specific thrust ``f``:

1. ``a_c = a_d + k_v (v_d - v) + k_p (p_d - p)`` per NED axis (``a_D`` only for the tilt);
2. rotate the horizontal part into the yaw frame, ``a_x = c_psi a_N + s_psi a_E``,
   ``a_y = -s_psi a_N + c_psi a_E``;
3. limit the horizontal magnitude so that the tilt stays below ``tilt_max`` and keep
   ``g - a_D >= min_lift g``;
4. ``theta_c = atan2(-a_x, g - a_D)``, ``phi_c = atan2(a_y, sqrt(a_x^2 + (g - a_D)^2))``.

The inner loop's reference system (form R12) is driven by these targets directly
(derivative option E2 of docs/ch03-quadrotor.md §6): the reference oscillator acts as the prefilter, so no
derivative of the commands is needed.  The cascade carries no stability proof.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PositionLoopGains:
    """Outer-loop gains (critically damped at ``omega_n = 1.2`` rad/s horizontally by default).

    Attributes
    ----------
    kp, kv : float
        Horizontal position and velocity gains [1/s^2], [1/s].
    kpz, kvz : float
        Vertical gains, used only to compute the tilt (the inner loop tracks ``z_d`` itself).
    tilt_max : float
        Largest commanded tilt [rad] (docs/ch03-quadrotor.md §6 step 3: well away from the J_3 singularity).
    min_lift : float
        Lower bound on ``(g - a_D) / g`` (the vehicle never asks for free fall to tilt).
    g : float
        Gravity [m/s^2].
    """

    kp: float = 1.44
    kv: float = 2.4
    kpz: float = 1.0
    kvz: float = 2.0
    tilt_max: float = math.radians(25.0)
    min_lift: float = 0.3
    g: float = 9.81

    def __post_init__(self) -> None:
        for name in ("kp", "kv", "kpz", "kvz"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"position-loop gain {name} must be >= 0")
        if not 0.0 < self.tilt_max < math.radians(80.0):
            raise ValueError("tilt_max must be in (0, 80) degrees")
        if not 0.0 < self.min_lift <= 1.0:
            raise ValueError("min_lift must be in (0, 1]")


def attitude_targets(
    gains: PositionLoopGains,
    position: np.ndarray,
    velocity: np.ndarray,
    yaw: float,
    pos_d: np.ndarray,
    vel_d: np.ndarray,
    acc_d: np.ndarray,
) -> tuple[float, float, float]:
    """Roll and pitch targets ``(phi_c, theta_c)`` and the tilt of the command (docs/ch03-quadrotor.md §6).

    Parameters
    ----------
    position, velocity : (3,)
        Measured NED position and NED velocity (``J_1 nu_1``).
    yaw : float
        Yaw used for the frame rotation (the measured one).
    pos_d, vel_d, acc_d : (3,)
        Desired NED position, velocity and acceleration.

    Returns
    -------
    phi_c, theta_c, tilt : float
        The targets and the tilt angle they command [rad].
    """
    g = gains.g
    aN = acc_d[0] + gains.kv * (vel_d[0] - velocity[0]) + gains.kp * (pos_d[0] - position[0])
    aE = acc_d[1] + gains.kv * (vel_d[1] - velocity[1]) + gains.kp * (pos_d[1] - position[1])
    aD = acc_d[2] + gains.kvz * (vel_d[2] - velocity[2]) + gains.kpz * (pos_d[2] - position[2])
    lift = max(g - aD, gains.min_lift * g)
    sp, cp = math.sin(yaw), math.cos(yaw)
    ax = cp * aN + sp * aE
    ay = -sp * aN + cp * aE
    a_max = lift * math.tan(gains.tilt_max)
    ah = math.hypot(ax, ay)
    if ah > a_max:
        scale = a_max / ah
        ax *= scale
        ay *= scale
    theta_c = math.atan2(-ax, lift)
    phi_c = math.atan2(ay, math.hypot(ax, lift))
    tilt = math.atan2(math.hypot(ax, ay), lift)
    return phi_c, theta_c, tilt
