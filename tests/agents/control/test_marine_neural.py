"""Chapter 4 neural MRAC (Theorems 4.3.1/4.3.2) on the fully actuated SQUID-2 hull (4.36)."""

import math

import numpy as np

from refswarm.agents.control.marine_neural import NeuralGains, NeuralMRAC, run_neural
from refswarm.dynamics.marine import FullyActuatedVehicle, l_matrix, mass_matrix, squid2


def _circle(t):
    om = 0.05
    c, s = math.cos(om * t), math.sin(om * t)
    xd = np.array([10 * c, 10 * s, om * t + math.pi / 2])
    dxd = np.array([-10 * om * s, 10 * om * c, om])
    ddxd = np.array([-10 * om * om * c, -10 * om * om * s, 0.0])
    return xd, dxd, ddxd


X0 = np.array([9.0, -1.0, 1.2, 0.0, 0.0, 0.0])
XR0 = np.array([10.0, 0.0, math.pi / 2, 0.0, 0.5, 0.05])


def test_known_model_law_gives_the_error_dynamics_422():  # Theorem 4.3.1
    p = squid2(1.0)
    g = NeuralGains(g1=0.5, g2=1.0)
    ctl = NeuralMRAC(g, mass_matrix(p), l_matrix(p), adapt=False)
    tr = run_neural(FullyActuatedVehicle(p), ctl, _circle, X0, XR0, 1.5, 1e-3, every=1)
    e1, e2 = tr.outputs["e1"], tr.outputs["e2"]
    h = 1e-3
    de2 = (e2[2:] - e2[:-2]) / (2 * h)
    # (4.22): de2/dt = -e2 - G2^{-1} Q1^T e1, with Q1^T = J^T(psi)
    psi = tr.x[1:-1, 2]
    jte1 = np.stack(
        [
            np.cos(psi) * e1[1:-1, 0] + np.sin(psi) * e1[1:-1, 1],
            -np.sin(psi) * e1[1:-1, 0] + np.cos(psi) * e1[1:-1, 1],
            e1[1:-1, 2],
        ],
        axis=1,
    )
    assert np.abs(de2 - (-e2[1:-1] - jte1 / g.g2)).max() < 1e-5


def test_adaptive_law_learns_from_wrong_estimates():  # Theorem 4.3.2, exact basis phi1
    p = squid2(1.0)
    g = NeuralGains(g1=0.5, g2=1.0, gamma1=5.0, gamma2=5.0)
    ctl = NeuralMRAC(g, 0.5 * mass_matrix(p), np.zeros((3, 10)))
    tr = run_neural(FullyActuatedVehicle(p), ctl, _circle, X0, XR0, 80.0, 1e-2, every=50)
    assert tr.diverged is None
    e1 = np.linalg.norm(tr.outputs["e1"], axis=1)
    assert e1[0] > 0.5 and e1[-1] < 0.05 and e1[-1] < e1[len(e1) // 2]
