"""The setpoint blend's matrix exponential (agents/vehicle.py::expm2) without SciPy."""

import numpy as np
import pytest
from scipy.linalg import expm

from refswarm.agents.vehicle import SetpointBlend, expm2


@pytest.mark.parametrize("zeta", [0.3, 0.999999, 1.0, 1.000001, 2.5])
@pytest.mark.parametrize("omega", [0.5, 2.0, 20.0])
@pytest.mark.parametrize("t", [0.005, 0.01, 0.5])
def test_the_closed_form_is_scipys_expm(zeta, omega, t):
    """Under-, critically and over-damped (and at the edges of the double root)."""
    A = np.array([[0.0, 1.0], [-omega * omega, -2.0 * zeta * omega]])
    ref = expm(A * t)
    assert np.allclose(expm2(A, t), ref, rtol=1e-12, atol=1e-14 * np.abs(ref).max())


def test_a_correction_decays_as_the_ode_says_and_the_blend_goes_idle():
    """c'' + 2 w c' + w^2 c = 0 from c(0) = 1, c'(0) = 0: c(t) = (1 + w t) e^(-w t)."""
    b = SetpointBlend(2, 0.01, omega=2.0)
    b.jump(np.array([-1.0, 0.0]), np.zeros(2))
    for k in range(1, 301):
        b.step()
        if k in (50, 300):
            t = k * 0.01
            assert abs(b.c[0] - (1 + 2 * t) * np.exp(-2 * t)) < 1e-12
    for _ in range(3000):
        b.step()
    assert b._idle and not np.any(b.c)
