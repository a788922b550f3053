"""The numerical example of Section 3.4 as ready-to-run closed loops (spec ch03 §5).

Printed data: the vehicle (m = 6, I = diag(5, 5, 1), gm = 10, l = 0.25, k = 2, d = 0.1,
T = 0.01 I4), the reference (omega_0 = 10.2 I4, A_rm = 38.8 I4), the gains
G1 = G2 = G3 = 10 I4, the initial state (z = +10 m, 22.5 deg in each angle, at rest), the
initial reference (11.25 deg in each angle, z = 0, at rest) and the desired trajectory.
Choices the text leaves open are the spec's proposals (§5.2): R8, T1 = T2 = 0.01,
sigma = 0, Theta(0) = Theta^*, actuators at rest, third desired component (a/2) sin(bt),
k_sz = 0.1 (L).  Scenario B lowers Gamma2 from the printed I12 to 1e-6 I12 (docs/ch03-quadrotor.md §5.4:
the printed rate makes the adaptive mode 1e4-1e11 rad/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from refswarm.agents.control.quadrotor import (
    QuadrotorController,
    QuadrotorControllerDesign,
    reference_input,
    theta_star,
)
from refswarm.dynamics.quadrotor import Quadrotor, QuadrotorParams

A_DES = np.pi / 12.0
B_DES = 2.0 * np.pi / 10.0
_AMP = np.array([A_DES, -A_DES, A_DES / 2.0, 0.0])
_Z_D = np.array([0.0, 0.0, 0.0, -10.0])


def desired(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``x_d(t) = [a sin bt, -a sin bt, (a/2) sin bt, -10]`` and its first three derivatives."""
    s, c = np.sin(B_DES * t), np.cos(B_DES * t)
    b = B_DES
    return _AMP * s + _Z_D, _AMP * (b * c), _AMP * (-b * b * s), _AMP * (-(b**3) * c)


@dataclass
class ExampleLoop:
    """Plant + Theorem 3.3.1 controller + R8 reference input of Section 3.4."""

    plant: Quadrotor
    controller: QuadrotorController
    z0: np.ndarray

    def rhs(self, t: float, z: np.ndarray) -> np.ndarray:
        x = z[:16]
        xd, dxd, ddxd, dddxd = desired(t)
        rs, drs = reference_input(self.controller.design, xd, dxd, ddxd, dddxd)
        dxc, p2 = self.controller.evaluate(z[16:], x, rs, drs)
        out = np.empty_like(z)
        out[:16] = self.plant.derivative(t, x, p2)
        out[16:] = dxc
        return out

    def command(self, t: float, z: np.ndarray) -> np.ndarray:
        xd, dxd, ddxd, dddxd = desired(t)
        rs, drs = reference_input(self.controller.design, xd, dxd, ddxd, dddxd)
        return self.controller.evaluate(z[16:], z[:16], rs, drs)[1]


def example_loop(
    adaptive: bool,
    convention: str = "L",
    k_sz: float | None = None,
    gamma2: float = 1e-6,
    theta_scale: tuple[float, float] = (1.0, 1.0),
) -> ExampleLoop:
    """Scenario A (``adaptive=False``: Gamma = 0, Theta = Theta^*) or B (Gamma1 = I8,
    Gamma2 = ``gamma2`` I12, Theta(0) = ``theta_scale`` * Theta^*) of docs/ch03-quadrotor.md §5.4."""
    params = QuadrotorParams(convention=convention)
    if k_sz is None:
        k_sz = 0.1 if convention == "L" else -0.1
    design = QuadrotorControllerDesign(
        k_sz=k_sz,
        Gamma1=np.ones(8) if adaptive else np.zeros(8),
        Gamma2=np.full(12, gamma2) if adaptive else np.zeros(12),
    )
    th1, th2 = theta_star(params, k_sz)
    ctrl = QuadrotorController(design, theta_scale[0] * th1, theta_scale[1] * th2)
    x0 = np.zeros(16)
    x0[2] = 10.0
    x0[3:6] = np.pi / 8.0
    xd, dxd, ddxd, dddxd = desired(0.0)
    rs, drs = reference_input(design, xd, dxd, ddxd, dddxd)
    xc0 = ctrl.initial_state(x0, np.array([np.pi / 16] * 3 + [0.0]), r_s0=rs, dr_s0=drs)
    return ExampleLoop(Quadrotor(params), ctrl, np.concatenate([x0, xc0]))
