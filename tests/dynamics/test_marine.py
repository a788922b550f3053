"""SQUID-2 model (5.1)-(5.6) and the Section 5.3 zero dynamics (spec AC-5.1..5.4)."""

import math

import numpy as np
import pytest

from refswarm.dynamics.integrate import simulate
from refswarm.dynamics.marine import (
    MarineParams,
    MarineVehicle,
    coriolis,
    damping,
    input_matrix,
    l_matrix,
    mass_matrix,
    perturbed,
    phi1,
    squid2,
    theta1_star,
    theta2v_star,
    zero_dynamics,
    zero_dynamics_jacobian,
    zero_dynamics_jacobian_printed,
)

THETA1_SPEC = np.array(
    [
        [-0.128914, 0, 0, -0.155073, 0, 0, 0, 0, 1.645249, 0.230448],
        [0, -0.108499, -0.059419, 0, -0.355972, -0.035829, 0.855414, -0.487994, 0, 0],
        [0, -1.273205, -0.446362, 0, -1.402519, -0.939649, -6.107115, -0.855414, 0, 0],
    ]
)


def test_derived_constants_match_spec_table():
    for l, m4, m5, a_s, th in (  # noqa: E741
        (0.5, 55.99690, 13.46160, 0.24040, (0.0188059, -0.0547762, 0.2278553)),
        (1.0, 99.73980, 19.58860, 0.19640, (0.0188059, -0.0398537, 0.2029241)),
    ):
        p = squid2(l)
        assert p.m4 == pytest.approx(m4, abs=1e-5)
        assert p.m5 == pytest.approx(m5, abs=1e-5)
        assert abs(p.a_s - a_s) < 5e-5  # AC-5.1
        np.testing.assert_allclose(theta2v_star(p), th, atol=1e-7)
        assert -theta2v_star(p)[1] / theta2v_star(p)[2] == pytest.approx(p.a_s, rel=1e-12)
    np.testing.assert_allclose(theta1_star(squid2(1.0)), THETA1_SPEC, atol=1e-6)
    np.testing.assert_allclose(theta1_star(squid2(0.5)), THETA1_SPEC, atol=1e-6)


def test_linear_in_parameters_form_equals_the_rigid_body_model():
    p = squid2(1.0)
    rng = np.random.default_rng(3)
    veh = MarineVehicle(p)
    for _ in range(5):
        nu = rng.normal(size=3)
        tau = rng.normal(size=2) * 10
        np.testing.assert_allclose(l_matrix(p) @ phi1(nu), (coriolis(p, nu) + damping(p, nu)) @ nu)
        ref = np.linalg.solve(mass_matrix(p), input_matrix(p) @ tau - l_matrix(p) @ phi1(nu))
        x = np.concatenate([[1.0, 2.0, 0.3], nu])
        dx = veh.derivative(x, tau)
        np.testing.assert_allclose(dx[3:], ref, rtol=1e-12, atol=1e-12)
        c, s = math.cos(0.3), math.sin(0.3)
        np.testing.assert_allclose(dx[:3], [c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]])
    # [0, l, 1] B = 0: the rudder moment does not enter m4 v + m5 r (Chapter 5)
    assert np.allclose(np.array([0.0, p.l, 1.0]) @ input_matrix(p), 0.0)


def test_perturbed_is_seeded_and_bounded_and_bad_parameters_are_rejected():
    p = squid2(1.0)
    q1, q2 = perturbed(p, 0.2, seed=7), perturbed(p, 0.2, seed=7)
    assert q1 == q2 and q1 != p and q1.l == p.l
    for name in ("m1", "dl2", "dq23"):
        assert 0.8 <= getattr(q1, name) / getattr(p, name) <= 1.2
    with pytest.raises(ValueError, match="l must be positive"):
        MarineParams(l=0.0)
    with pytest.raises(ValueError, match="finite"):
        MarineParams(m1=float("nan"))


EIG_L1 = {
    0.0: (2.4580, -1.4553),
    0.10: (4.4204, -1.6488),
    0.15: (8.3328, -1.8172),
    0.19: (53.6957, -2.0453),
    0.20: (-91.5237, -2.1305),
    0.21: (-23.0851, -2.2373),
    0.25: (-3.4752 + 1.0147j, -3.4752 - 1.0147j),
    0.60: (-0.7662 + 1.0741j, -0.7662 - 1.0741j),
    2.25: (-0.4328 + 0.3934j, -0.4328 - 0.3934j),
}
EIG_L05 = {
    0.0: (2.3779, -1.7971),
    0.20: (10.8797, -2.3373),
    0.25: (-38.5166, -2.7780),
    0.30: (-3.7569 + 1.7669j, -3.7569 - 1.7669j),
    0.50: (-1.2583 + 1.5408j, -1.2583 - 1.5408j),
}


def _match(ev, expect, rel=1e-3):
    ev = sorted(ev, key=lambda z: (z.real, z.imag))
    ex = sorted(np.array(expect, dtype=complex), key=lambda z: (z.real, z.imag))
    for a, b in zip(ev, ex, strict=True):
        assert abs(a - b) <= rel * abs(b) + 1e-4


def test_corrected_jacobian_matches_finite_differences_and_the_spec_table():
    for l, table in ((1.0, EIG_L1), (0.5, EIG_L05)):  # noqa: E741
        p = squid2(l)
        for a, expect in table.items():
            jac = zero_dynamics_jacobian(p, a)
            _match(np.linalg.eigvals(jac), expect)  # AC-5.3
            if abs(a - p.a_s) < 0.005:
                continue
            eps = 1e-8
            fd = np.empty((2, 2))
            for j in range(2):
                d = np.zeros(2)
                d[j] = eps
                fd[:, j] = (
                    zero_dynamics(p, a, d, np.array([1.0, 0.0]))
                    - zero_dynamics(p, a, -d, np.array([1.0, 0.0]))
                ) / (2 * eps)
            assert np.max(np.abs(fd - jac)) <= 1e-5 * np.max(np.abs(jac))  # AC-5.2
    # the printed (5.27)-(5.29) keep a positive eigenvalue above a_s (AMB-10)
    _match(np.linalg.eigvals(zero_dynamics_jacobian_printed(squid2(1.0), 0.3)), (-15.7986, 0.4292))


def test_stability_switch_at_a_s_and_singular_growth():
    for l in (1.0, 0.5):  # noqa: E741
        p = squid2(l)
        grid = np.arange(0.0, 0.5, 1e-4)
        mx = []
        for a in grid:
            ev = np.linalg.eigvals(zero_dynamics_jacobian(p, a))
            if a <= p.a_s - 0.005:
                assert ev.real.max() > 0 and ev.real.min() < 0
            elif a >= p.a_s + 0.005:
                assert ev.real.max() < 0
            mx.append(np.abs(ev).max())
        assert max(mx) > 1e3


def test_zero_dynamics_converge_above_a_s_and_leave_below():  # AC-5.4
    p = squid2(1.0)
    xr2 = np.array([1.0, 0.0])
    for a, converges in ((0.3, True), (0.1, False)):
        tr = simulate(
            lambda t, s, a=a: zero_dynamics(p, a, s, xr2),
            [0.05, 0.0],
            20.0,
            2e-3,
            every=50,
            stop_on_divergence=True,
        )
        if converges:
            assert np.max(np.abs(tr.x[-1])) < 1e-3
        else:
            assert np.max(np.abs(tr.x[:, 0])) > 1.0  # heads for psi ~ pi (stern-first)
