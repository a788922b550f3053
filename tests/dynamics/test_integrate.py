"""Fixed-step RK4: order of convergence, determinism, divergence reporting."""

import numpy as np
import pytest

from refswarm.dynamics.integrate import SimulationDiverged, rk4_step, simulate


def oscillator(t, x):
    return np.array([x[1], -x[0]])


def test_rk4_converges_at_fourth_order_on_a_known_solution():
    errors = []
    for h in (0.1, 0.05, 0.025):
        traj = simulate(oscillator, [1.0, 0.0], 2.0, h)
        errors.append(np.max(np.abs(traj.x[-1] - [np.cos(2.0), -np.sin(2.0)])))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.9) and np.all(orders < 4.1), orders


def test_time_varying_rhs_is_integrated_at_the_right_stage_times():
    # dx/dt = 5 t^4 has the solution t^5; RK4 is exact for polynomials up to degree 4 in t
    traj = simulate(lambda t, x: np.array([4.0 * t**3]), [0.0], 1.0, 0.1)
    assert abs(traj.x[-1, 0] - 1.0) < 1e-13


def test_same_inputs_give_the_same_bits():
    a = simulate(oscillator, [1.0, 0.5], 3.0, 0.01).x
    b = simulate(oscillator, [1.0, 0.5], 3.0, 0.01).x
    assert np.array_equal(a, b)


def test_sampling_every_k_steps_keeps_first_and_last():
    traj = simulate(oscillator, [1.0, 0.0], 1.0, 0.01, every=30)
    assert traj.t[0] == 0.0 and abs(traj.t[-1] - 1.0) < 1e-12
    assert np.allclose(np.diff(traj.t[:-1]), 0.3)


def test_non_finite_state_is_reported_with_its_time():
    def blow_up(t, x):
        return np.array([x[0] ** 3])

    with pytest.raises(SimulationDiverged) as info:
        simulate(blow_up, [1.0], 2.0, 0.01)
    assert 0.4 < info.value.t < 0.6  # exact blow-up time is 0.5 s
    traj = simulate(blow_up, [1.0], 2.0, 0.01, stop_on_divergence=True)
    assert traj.diverged is not None and np.all(np.isfinite(traj.x))


def test_step_that_does_not_divide_the_horizon_is_refused():
    with pytest.raises(ValueError, match="does not divide"):
        simulate(oscillator, [1.0, 0.0], 1.0, 0.3)
    with pytest.raises(ValueError, match="positive"):
        simulate(oscillator, [1.0, 0.0], 1.0, -0.1)


def test_single_step_matches_taylor_expansion_of_the_exponential():
    h = 0.1
    x1 = rk4_step(lambda t, x: -x, 0.0, np.array([1.0]), h)
    assert abs(x1[0] - (1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24)) < 1e-15
