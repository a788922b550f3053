"""The Chapter 3 quadrotor model (3.4)-(3.13): mixer, hover trim, conventions L and P."""

import numpy as np
import pytest

from refswarm.dynamics.integrate import rk4_step
from refswarm.dynamics.quadrotor import (
    J1,
    J2,
    LAMBDA,
    LAMBDA_INV,
    Quadrotor,
    QuadrotorParams,
    actuator_steady_state,
    hover_p2,
    hover_state,
    perturbed,
)


def test_mixer_inverse_is_the_integer_matrix():
    assert np.allclose(LAMBDA @ LAMBDA_INV, np.eye(4), atol=1e-15)
    assert np.array_equal(LAMBDA_INV, np.round(LAMBDA_INV))
    assert np.allclose(np.linalg.inv(LAMBDA), LAMBDA_INV, atol=1e-14)


@pytest.mark.parametrize("conv,sign", [("L", -1.0), ("P", 1.0)])
def test_hover_pwm_and_equilibrium(conv, sign):
    p = QuadrotorParams(convention=conv)
    p2 = hover_p2(p)
    assert np.allclose(p2, sign * 0.073575, atol=1e-9, rtol=0)
    # hover at rest with the actuators at their steady state is an equilibrium
    x = hover_state(p, (1.0, -2.0, -10.0), yaw=0.3)
    assert np.allclose(actuator_steady_state(p, p2), x[12:16], atol=1e-12)
    dx = Quadrotor(p).derivative(0.0, x, p2)
    assert np.max(np.abs(dx)) < 1e-12


def test_steady_state_torques_of_the_plus_layout():
    """Spec §1.4: tau_phi = gm^2 l k (p4 - p2), tau_theta = gm^2 l k (p1 - p3), ..."""
    p = QuadrotorParams(convention="P")
    p2 = np.array([0.1, 0.2, 0.3, 0.5])
    tau = actuator_steady_state(p, p2)
    g2 = p.gm**2
    assert tau[0] == pytest.approx(g2 * p.k * p2.sum())
    assert tau[1] == pytest.approx(g2 * p.l * p.k * (p2[3] - p2[1]))
    assert tau[2] == pytest.approx(g2 * p.l * p.k * (p2[0] - p2[2]))
    assert tau[3] == pytest.approx(g2 * p.d * (p2[0] - p2[1] + p2[2] - p2[3]))


def test_conventions_differ_only_in_transport_factor_and_thrust_sign():
    rng = np.random.default_rng(3)
    x = rng.normal(size=16)
    x[3:5] *= 0.3
    p2 = rng.normal(size=4)
    dL = Quadrotor(QuadrotorParams(convention="L")).derivative(0.0, x, p2)
    dP = Quadrotor(QuadrotorParams(convention="P")).derivative(0.0, x, p2)
    same = [0, 1, 2, 3, 4, 5, 9, 10, 11, 12, 13, 14, 15]
    assert np.array_equal(dL[same], dP[same])
    # thrust enters dw/dt with opposite signs: the difference in dw is 2 f_z/m + transport
    u, v, w, p, q, r = x[6:12]
    m = 6.0
    assert dL[8] - dP[8] == pytest.approx((1 / m - 1) * (q * u - p * v) + 2 * x[12] / m)


def test_free_fall_and_thrust_direction_in_convention_P():
    p = QuadrotorParams(convention="P")
    x = np.zeros(16)
    d = Quadrotor(p).derivative(0.0, x, np.zeros(4))
    assert d[8] == pytest.approx(9.81)  # falls (z down) at g with no thrust
    x[12] = 2 * p.m * p.g  # twice the weight, along -z_b
    d = Quadrotor(p).derivative(0.0, x, np.zeros(4))
    assert d[8] == pytest.approx(-9.81)


def test_kinematics_rotation_and_rates():
    rng = np.random.default_rng(4)
    for _ in range(5):
        eta2 = rng.uniform(-1.0, 1.0, 3)
        R = J1(eta2)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0)
        # J2 inverts the Euler-rate map: nu2 = W(eta2) deta2
        sf, cf, st, ct = np.sin(eta2[0]), np.cos(eta2[0]), np.sin(eta2[1]), np.cos(eta2[1])
        W = np.array([[1, 0, -st], [0, cf, sf * ct], [0, -sf, cf * ct]])
        assert np.allclose(J2(eta2) @ W, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("conv", ["L", "P"])
def test_held_step_matches_rk4_of_the_derivative_bitwise(conv):
    rng = np.random.default_rng(5)
    q = Quadrotor(perturbed(QuadrotorParams(convention=conv)))
    for _ in range(3):
        x = rng.normal(size=16)
        p2 = rng.normal(size=4)
        ref = rk4_step(lambda t, y, p2=p2: q.derivative(t, y, p2), 0.0, x, 0.004)
        assert np.array_equal(q.step_held(x, p2, 0.004), ref)


def test_perturbation_helper_and_validation():
    p = QuadrotorParams(convention="P")
    q = perturbed(p)
    assert q.m == pytest.approx(7.8) and q.ix == pytest.approx(4.0) and q.iz == pytest.approx(0.8)
    assert q.k == p.k and q.convention == "P"
    assert perturbed(p, 1.0, 1.0, k=0.9).k == pytest.approx(1.8)
    with pytest.raises(ValueError, match="unknown"):
        perturbed(p, nope=2.0)
    with pytest.raises(ValueError, match="convention"):
        QuadrotorParams(convention="X")
    with pytest.raises(ValueError, match="m must be positive"):
        QuadrotorParams(m=-1.0)
    with pytest.raises(ValueError, match="time constants"):
        QuadrotorParams(T=(0.01, 0.01, 0.01))
