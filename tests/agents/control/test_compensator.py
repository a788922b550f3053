"""Algebra of Theorems 2.3.1 / 2.4.1 (docs/ch02-saturation.md §6.1 D3-D5, §6.2 L3)."""

import numpy as np
import pytest

from refswarm.agents.control.compensator import ThetaRSingular
from refswarm.missions.reproduce import ch2_setups as setups
from refswarm.missions.reproduce.ch2 import lienard_run

RNG = np.random.default_rng(20090101)


def _setups():
    return {
        "lienard": setups.lienard("D"),
        "lienard-F": setups.lienard("F1"),
        "spacecraft": setups.spacecraft(True),
        "scalar": setups.scalar(3.0),
    }


@pytest.mark.parametrize("name", ["lienard", "lienard-F", "spacecraft", "scalar"])
def test_matching_conditions_hold_with_the_sign_corrected_ideal_parameters(name):
    s = _setups()[name]
    d, true, plant = s.controller.design, s.true, s.plant
    n, m, sdim = d.n, d.m, d.s
    B = plant.B
    Theta = true.Theta1[:, :sdim]
    assert np.max(np.abs(B @ d.Lambda @ true.Theta_r - d.reference.Br)) < 1e-12  # (2.5)
    for _ in range(100):
        x = RNG.uniform(-1.5, 1.5, n)
        u = RNG.uniform(-2, 2, m)
        f = plant.derivative(0.0, x, np.zeros(m))
        F = d.regressor(x)
        assert np.max(np.abs(f + B @ d.Lambda @ Theta @ F - d.reference.Ar @ x)) < 1e-12  # (2.4)
        dx = plant.derivative(0.0, x, u)
        phi2 = np.concatenate([F, u])
        assert np.max(np.abs(dx - d.reference.Ar @ x - true.Theta2 @ phi2)) < 1e-12  # (M)


def _fc_transcribed(ctrl, xc, x, r):
    """(2.38) and (2.41) transcribed literally, independent of AdaptiveCompensator.evaluate."""
    d = ctrl.design
    z = ctrl.unpack(xc)
    n, m, s = ctrl.n, ctrl.m, ctrl.s
    P, K, Lam = d.P, d.K, d.Lambda
    Ar, Br, Tr_inv = d.reference.Ar, d.reference.Br, np.linalg.inv(d.reference.Tr)
    xr1, xr2, u = z["xr1"], z["xr2"], z["u"]
    T1, Tr_, T2, T3 = z["Theta1"], z["Theta_r"], z["Theta2"], z["Theta3"]
    e = x - xr1
    P2 = P[:, n - m :]
    phi1 = np.concatenate([d.regressor(x), K @ e, -0.5 * d.k_lambda * P @ e])
    ud = Lam @ (T1 @ phi1 + Tr_ @ xr2)
    eu = u - ud
    phi2 = np.concatenate([d.regressor(x), u])
    N = np.vstack([K, -0.5 * d.k_lambda * P])
    h = Lam @ T1 @ np.vstack([d.jacobian(x), N])
    dxr1 = Ar @ xr1 + Br @ xr2
    g = (
        Lam
        @ (
            -P2.T @ e * (phi1 @ d.Gamma1 @ phi1 + xr2 @ d.Gamma_r @ xr2)
            - T1[:, s:] @ N @ dxr1
            + Tr_ @ Tr_inv @ (r - xr2)
        )
        + h @ Ar @ x
    )
    return g + h @ T2 @ phi2 - 2 * T3 @ P @ e - d.Ku @ eu


def _random_state(s):
    ctrl = s.controller
    xc = ctrl.initial_state() + RNG.normal(scale=0.3, size=ctrl.n_states)
    x = RNG.uniform(-1, 1, ctrl.n)
    return xc, x


@pytest.mark.parametrize("name", ["lienard", "spacecraft", "scalar"])
def test_H_is_f_c_of_2_41_as_a_function_of_r_and_its_inverse_is_exact(name):
    s = _setups()[name]
    ctrl = s.controller
    for _ in range(20):
        xc, x = _random_state(s)
        r = RNG.normal(size=ctrl.m)
        _, out = ctrl.evaluate(0.0, xc, x, r)
        fc = _fc_transcribed(ctrl, xc, x, r)
        assert np.max(np.abs(out["du_star"] - fc)) < 1e-9 * max(1.0, np.max(np.abs(fc)))
        # H^{-1}(S, v) then H gives back v (D5)
        c = ctrl.evaluate(0.0, xc, x, np.zeros(ctrl.m))[1]["du_star"]
        Theta_r = ctrl.unpack(xc)["Theta_r"]
        M = ctrl.design.Lambda @ Theta_r @ np.linalg.inv(ctrl.design.reference.Tr)
        v = RNG.normal(size=ctrl.m)
        r_inv = np.linalg.solve(M, v - c)
        v_back = ctrl.evaluate(0.0, xc, x, r_inv)[1]["du_star"]
        assert np.max(np.abs(v_back - v)) < 1e-10 * max(1.0, np.max(np.abs(c)))


def test_reference_input_is_untouched_when_no_limit_is_active():
    s = setups.lienard("D")
    ctrl = s.controller
    xc, x = ctrl.initial_state(), s.x0
    c = ctrl.evaluate(0.0, xc, x, np.zeros(1))[1]["du_star"]
    M = ctrl.design.Lambda @ ctrl.unpack(xc)["Theta_r"] / ctrl.design.reference.Tr
    r_d = np.linalg.solve(M, 0.5 - c)  # candidate rate 0.5, inside |du| <= 2
    _, out = ctrl.evaluate(0.0, xc, x, r_d)
    assert np.all(out["sigma"] == 1.0)
    assert np.array_equal(out["r"], r_d)


def test_applied_rate_equals_sigma_times_candidate_and_H_of_modified_r():
    s = setups.spacecraft(True)
    ctrl = s.controller
    hits = 0
    for _ in range(50):
        xc, x = _random_state(s)
        xc[ctrl.slices["u"]] = RNG.uniform(-1, 1, 3)
        _, out = ctrl.evaluate(0.0, xc, x, RNG.normal(size=3))
        assert np.array_equal(out["du"], out["sigma"] * out["du_star"])  # (2.72), as named
        assert np.all(np.abs(out["du"]) <= 0.5 + 1e-12)
        # (2.74): du = H(S, r) with the recomputed r
        again = ctrl.evaluate(0.0, xc, x, out["r"])[1]["du_star"]
        assert np.max(np.abs(again - out["du"])) < 1e-9 * max(1.0, np.max(np.abs(out["du_star"])))
        hits += np.any(out["sigma"] < 1.0)
    assert hits > 10


def test_du_d_closed_form_matches_finite_differences_along_an_unconstrained_run():
    run = lienard_run("C")
    ctrl, true = run.setup.controller, run.setup.true
    r_d = run.setup.reference_input()
    h = run.setup.h
    ud = run.traj.outputs["u_d"][:, 0]
    fd = (ud[2:] - ud[:-2]) / (2 * h)
    closed = []
    idx = np.arange(1, run.t.size - 1, 7)
    for k in idx:
        xc = run.xc[k].copy()
        xc[ctrl.slices["Theta2"]] = true.Theta2.ravel()
        _, out = ctrl.evaluate(run.t[k], xc, run.x[k], r_d(run.t[k]))
        p = ctrl.design.P @ out["e"]
        Theta3 = ctrl.unpack(xc)["Theta3"]
        closed.append(out["du"] + 2 * Theta3 @ p + ctrl.design.Ku @ out["e_u"])
    closed = np.array(closed)[:, 0]
    err = np.max(np.abs(closed - fd[idx - 1])) / np.max(np.abs(closed))
    assert err < 1e-4, err


def test_singular_theta_r_stops_the_run_with_a_clear_error():
    s = setups.spacecraft(True)
    ctrl = s.controller
    xc = ctrl.initial_state()
    xc[ctrl.slices["Theta_r"]] = np.diag([1.0, 1.0, 1e-9]).ravel()
    with pytest.raises(ThetaRSingular, match="singular"):
        ctrl.post_step(xc)
