"""A marine vehicle, the reference system (4.7) and a Chapter 5-6 tracking law in one loop.

Closed-loop state (float64)::

    z[0:6]   [x, y, psi, u, v, r]   the true plant (refswarm.dynamics.marine)
    z[6:10]  [x_r11, x_r12, x_r21, x_r22]   reference system (4.7)
    z[10:]   the controller's states (estimates, predictor, filter)

The desired reference input is (6.53), ``r_s = omega0^{-2}(xdd_d + 2 zeta omega0 xd_d +
omega0^2 x_d)``; a saturating law returns the reference input it actually used (docs/ch05-06-marine.md §9.6),
and that one drives the reference model.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from refswarm.agents.control.marine_common import ReferenceParams
from refswarm.dynamics.integrate import Trajectory, simulate
from refswarm.dynamics.marine import MarineVehicle

#: desired(t) -> (x_d, y_d, xdot_d, ydot_d, xddot_d, yddot_d)
Desired = Callable[[float], tuple[float, float, float, float, float, float]]


@dataclass(frozen=True)
class CirclePath:
    """``x_d = R[cos(phi0 + s Omega t), sin(...)]`` about the origin (docs/ch05-06-marine.md §9.0, DECIDE-13)."""

    radius: float = 10.0
    speed: float = 1.0
    phi0: float = math.pi / 4
    direction: float = 1.0

    def __call__(self, t: float) -> tuple[float, float, float, float, float, float]:
        om = self.direction * self.speed / self.radius
        ph = self.phi0 + om * t
        c, s = math.cos(ph), math.sin(ph)
        rr = self.radius
        return rr * c, rr * s, -rr * om * s, rr * om * c, -rr * om * om * c, -rr * om * om * s


@dataclass(frozen=True)
class EightPath:
    """The octomorphic path (6.14): ``x_d = A[sin(w t), sin(w t / 2)]``."""

    amplitude: float = 10.0
    omega: float = 0.1

    def __call__(self, t: float) -> tuple[float, float, float, float, float, float]:
        w, aa = self.omega, self.amplitude
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(0.5 * w * t), math.cos(0.5 * w * t)
        return (
            aa * s1,
            aa * s2,
            aa * w * c1,
            0.5 * aa * w * c2,
            -aa * w * w * s1,
            -0.25 * aa * w * w * s2,
        )


def reference_input(
    ref: ReferenceParams, d: tuple[float, float, float, float, float, float]
) -> tuple[float, float]:
    """(6.53) = (3.21): the input that makes the reference converge to ``x_d``."""
    w2 = ref.omega0**2
    z2 = 2.0 * ref.zeta * ref.omega0
    return (d[4] + z2 * d[2] + w2 * d[0]) / w2, (d[5] + z2 * d[3] + w2 * d[1]) / w2


class MarineLoop:
    """Plant + reference + law; ``run(t_final, h, every) -> Trajectory`` with logged outputs.

    ``controller`` must provide ``n_states``, ``initial_state()``, ``ref`` (its
    :class:`ReferenceParams`) and ``control(t, x, xr, rs_d, xc, log) -> (tau1, tau2, rs1, rs2,
    dxc, outputs)``.
    """

    def __init__(
        self,
        vehicle: MarineVehicle,
        controller,
        desired: Desired,
        x0: np.ndarray,
        xr0: np.ndarray,
    ) -> None:
        self.vehicle = vehicle
        self.controller = controller
        self.desired = desired
        self.ref = controller.ref
        self.z0 = np.concatenate(
            [np.asarray(x0, float), np.asarray(xr0, float), controller.initial_state()]
        )

    def rhs(self, t: float, z: np.ndarray, log: bool = False):
        zl = z.tolist()
        d = self.desired(t)
        rs_d = reference_input(self.ref, d)
        x, xr, xc = zl[0:6], zl[6:10], zl[10:]
        tau1, tau2, rs1, rs2, dxc, out = self.controller.control(t, x, xr, rs_d, xc, log)
        psi, u, v, r = x[2], x[3], x[4], x[5]
        c, s = math.cos(psi), math.sin(psi)
        du, dv, dr = self.vehicle.nu_dot(u, v, r, tau1, tau2)
        w2 = self.ref.omega0**2
        z2 = 2.0 * self.ref.zeta * self.ref.omega0
        dz = [
            c * u - s * v,
            s * u + c * v,
            r,
            du,
            dv,
            dr,
            xr[2],
            xr[3],
            -w2 * xr[0] - z2 * xr[2] + w2 * rs1,
            -w2 * xr[1] - z2 * xr[3] + w2 * rs2,
        ]
        dz.extend(dxc)
        if log:
            out = dict(out)
            out.update(x_d=d[0], y_d=d[1], tau1=tau1, tau2=tau2, rs1=rs1, rs2=rs2, rs_d1=rs_d[0])
            return out
        return np.array(dz)

    def observe(self, t: float, z: np.ndarray) -> dict:
        return self.rhs(t, z, log=True)

    def run(self, t_final: float, h: float, every: int = 1) -> Trajectory:
        """Fixed-step RK4 (DECIDE-17); a singular law or a blow-up ends the run early."""
        return simulate(
            self.rhs,
            self.z0,
            t_final,
            h,
            observe=self.observe,
            every=every,
            stop_on_divergence=True,
        )
