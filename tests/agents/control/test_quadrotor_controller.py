"""Theorem 3.3.1 as spec ch03 rebuilds it: Theta^*, J_3, the error identities, the reference."""

import numpy as np
import pytest
from scipy.linalg import expm

from refswarm.agents.control.quadrotor import (
    PI,
    QuadrotorController,
    QuadrotorControllerDesign,
    SingularAttitude,
    j3,
    j3_inverse,
    j3_inverse_dot,
    mass_matrix,
    reference_input,
    script_b,
    theta_star,
)
from refswarm.dynamics.quadrotor import Quadrotor, QuadrotorParams
from refswarm.missions.reproduce.ch3_setups import desired


@pytest.mark.parametrize("conv,ksz", [("L", 0.1), ("P", -0.1)])
def test_theta_star_tables(conv, ksz):
    p = QuadrotorParams(convention=conv)
    th1, th2 = theta_star(p, ksz)
    e1 = np.zeros((4, 8))
    e1[0, 0], e1[1, 1], e1[2, 2] = -4.0, 4.0, 0.0
    e1[3, 3] = 1.0 if conv == "L" else -6.0
    e1[0, 4], e1[1, 5], e1[2, 6], e1[3, 7] = 5.0, 5.0, 1.0, 6.0 / abs(ksz)
    assert np.allclose(th1, e1, atol=1e-12, rtol=0)
    e2 = np.zeros((4, 12))
    e2[[0, 1, 2, 3], [0, 1, 2, 3]] = [0.005, 0.02, 0.02, 0.1]
    e2[0, 7] = 0.01 * abs(ksz) / (100 * 2 * 6)
    e2[1, 4] = e2[2, 5] = 4e-5
    # The spec's table prints (4,7) = 1e-4; its own formula T_4 / (gm^2 d i_z) and the check
    # calB Theta_2^* = [T^-1 | Pi^T M^-1 | I4] below give 0.01 / (100 * 0.1 * 1) = 1e-3.
    e2[3, 6] = 1e-3
    e2[[0, 1, 2, 3], [8, 9, 10, 11]] = [5e-5, 2e-4, 2e-4, 1e-3]
    assert np.allclose(th2, e2, atol=1e-12, rtol=0)
    M = mass_matrix(p, ksz)
    want = np.hstack([np.diag(1 / np.array(p.T)), PI.T @ np.linalg.inv(M), np.eye(4)])
    assert np.allclose(script_b(p) @ th2, want, atol=1e-12)
    assert np.allclose(np.diag(script_b(p)), [2e4, 5e3, 5e3, 1e3])


def test_sign_rule_for_k_sz():
    with pytest.raises(ValueError, match="sign rule"):
        theta_star(QuadrotorParams(convention="P"), 0.1)
    with pytest.raises(ValueError, match="sign rule"):
        theta_star(QuadrotorParams(convention="L"), -1.0)


def test_j3_inverse_and_its_derivative():
    rng = np.random.default_rng(7)
    for _ in range(5):
        phi, th = rng.uniform(-1.0, 1.0, 2)
        assert np.allclose(j3(phi, th) @ j3_inverse(phi, th), np.eye(4), atol=1e-12)
        dphi, dth = rng.normal(size=2)
        h = 1e-6
        fd = (
            j3_inverse(phi + h * dphi, th + h * dth) - j3_inverse(phi - h * dphi, th - h * dth)
        ) / (2 * h)
        an = j3_inverse_dot(phi, th, dphi, dth)
        assert np.max(np.abs(fd - an)) <= 1e-6 * max(1.0, np.max(np.abs(an)))


def _random_loop(rng, conv, form):
    p = QuadrotorParams(convention=conv)
    ksz = rng.choice([0.1, 1.0]) * (1 if conv == "L" else -1)
    design = QuadrotorControllerDesign(
        k_sz=ksz,
        T1=rng.uniform(0.005, 0.05, 4),
        T2=rng.uniform(0.005, 0.05, 8),
        sigma1=rng.uniform(0.0, 0.3),
        sigma2=rng.uniform(0.0, 0.3),
        Gamma1=rng.uniform(0.1, 2.0, 8),
        Gamma2=rng.uniform(1e-6, 1e-3, 12),
        T_r=None if form == "R8" else rng.uniform(0.02, 0.2, 4),
    )
    th1, th2 = theta_star(p, ksz)
    ctrl = QuadrotorController(
        design,
        th1 * (1 + 0.3 * rng.standard_normal((4, 8))),
        th2 * (1 + 0.3 * rng.standard_normal((4, 12))),
    )
    x = rng.normal(size=16) * 0.4
    x[12] = -p.s_T * p.m * p.g * (1 + 0.2 * rng.normal())
    xc = ctrl.initial_state(
        x, rng.normal(size=4) * 0.3, rng.normal(size=4) * 0.3, r_s0=np.zeros(4), dr_s0=np.zeros(4)
    )
    xc = xc + rng.normal(size=xc.size) * 1e-2  # filters off their targets: alpha != 0
    return p, design, ctrl, np.concatenate([x, xc]), (th1, th2)


@pytest.mark.parametrize("form", ["R8", "R12"])
@pytest.mark.parametrize("conv", ["L", "P"])
def test_error_dynamics_identities_342_344(conv, form):
    """Central differences of e_p, e_v, e_tau along the closed loop match (3.42)-(3.44)."""
    rng = np.random.default_rng({"L": 11, "P": 12}[conv] + (0 if form == "R8" else 100))
    worst = 0.0
    for _ in range(5):
        p, design, ctrl, z, (th1s, th2s) = _random_loop(rng, conv, form)
        plant = Quadrotor(p)
        t0 = rng.uniform(0.0, 10.0)

        def inputs(t, design=design):
            return reference_input(design, *desired(t))

        def rhs(t, z, ctrl=ctrl, plant=plant, inputs=inputs):
            rs, drs = inputs(t)
            dxc, p2 = ctrl.evaluate(z[16:], z[:16], rs, drs)
            return np.concatenate([plant.derivative(t, z[:16], p2), dxc])

        def sig(t, z, ctrl=ctrl, inputs=inputs):
            return ctrl.signals(z[16:], z[:16], *inputs(t))

        h = 1e-6
        f = rhs(t0, z)
        sp, sm, s0 = sig(t0 + h, z + h * f), sig(t0 - h, z - h * f), sig(t0, z)
        J = j3(z[3], z[4])
        Mi = np.linalg.inv(mass_matrix(p, design.k_sz))
        rhs_p = -design.G1 * s0["e_p"] + J @ (s0["alpha1"] + s0["e_v"] - 0.5 * J.T @ s0["e_p"])
        rhs_v = (
            -J.T @ s0["e_p"]
            - design.G2 * s0["e_v"]
            + Mi @ (th1s @ s0["alpha2"] - (s0["theta1"] - th1s) @ s0["phi1"] + PI @ s0["e_tau"])
        )
        rhs_t = (
            -PI.T @ Mi @ s0["e_v"]
            - design.G3 * s0["e_tau"]
            - script_b(p) @ (s0["theta2"] - th2s) @ s0["phi2"]
        )
        for name, r in (("e_p", rhs_p), ("e_v", rhs_v), ("e_tau", rhs_t)):
            fd = (sp[name] - sm[name]) / (2 * h)
            rel = np.max(np.abs(fd - r)) / max(1.0, np.max(np.abs(r)))
            worst = max(worst, rel)
    assert worst < 1e-6, worst


def test_reference_exact_solution():
    """R8 reference driven by (3.21) converges as e^{A_r t} (3.22), plant-independent."""
    design = QuadrotorControllerDesign()
    ctrl = QuadrotorController(design, np.zeros((4, 8)), np.zeros((4, 12)))
    xc0 = np.zeros(ctrl.n_states)
    xc0[0:4] = [np.pi / 16] * 3 + [0.0]
    Ar = np.block(
        [[np.zeros((4, 4)), np.eye(4)], [-np.diag(design.omega0**2), -np.diag(design.A_rm)]]
    )
    xd0, dxd0, _, _ = desired(0.0)
    e0 = np.concatenate([xc0[0:4] - xd0, xc0[4:8] - dxd0])
    h, t, x = 1e-3, 0.0, xc0[0:8].copy()

    def f(t, x):
        rs, drs = reference_input(design, *desired(t))
        full = xc0.copy()
        full[0:8] = x
        dd, _, _ = ctrl._reference(full, rs, drs)
        return np.concatenate([x[4:8], dd])

    spec = {0.5: (0.0489846, 2.55437), 1.0: (0.0115025, 0.599815), 2.0: (6.3425e-4, 0.0330738)}
    for k in range(2000):
        k1 = f(t, x)
        k2 = f(t + h / 2, x + h / 2 * k1)
        k3 = f(t + h / 2, x + h / 2 * k2)
        k4 = f(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t = (k + 1) * h
        key = round(t, 6)
        if key in spec:
            xd, dxd, _, _ = desired(t)
            err = np.concatenate([x[0:4] - xd, x[4:8] - dxd])
            exact = expm(Ar * t) @ e0
            assert np.max(np.abs(err - exact)) < 1e-6
            assert exact[0] == pytest.approx(spec[key][0], rel=1e-4)
            assert abs(exact[3]) == pytest.approx(spec[key][1], rel=1e-4)


def test_command_is_affine_in_the_reference_input_r12():
    rng = np.random.default_rng(21)
    p, design, ctrl, z, _ = _random_loop(rng, "P", "R12")
    xc, x = z[16:], z[:16]
    h0, H1, cached = ctrl.command_map(xc, x)
    for _ in range(3):
        rs = rng.normal(size=4)
        d_full, p2_full = ctrl.evaluate(xc, x, rs)
        d_fast, p2_fast = ctrl.evaluate_with(xc, x, rs, cached)
        assert np.allclose(p2_full, h0 + H1 @ rs, rtol=1e-12, atol=1e-12)
        assert np.allclose(p2_fast, p2_full, rtol=1e-12, atol=1e-12)
        assert np.allclose(d_fast, d_full, rtol=1e-12, atol=1e-12)


def test_design_validation_and_singularity_guard():
    with pytest.raises(ValueError, match="G1"):
        QuadrotorControllerDesign(G1=np.array([1.0, -1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="T2"):
        QuadrotorControllerDesign(T2=np.ones(4))
    with pytest.raises(ValueError, match="k_sz"):
        QuadrotorControllerDesign(k_sz=0.0)
    with pytest.raises(ValueError, match="4 x 8"):
        QuadrotorController(QuadrotorControllerDesign(), np.zeros((4, 4)), np.zeros((4, 12)))
    ctrl = QuadrotorController(QuadrotorControllerDesign(), *theta_star(QuadrotorParams(), 0.1))
    x = np.zeros(16)
    x[4] = np.pi / 2 - 0.01
    with pytest.raises(SingularAttitude):
        ctrl.evaluate(np.zeros(ctrl.n_states), x, np.zeros(4), np.zeros(4))


def test_conventions_give_the_same_attitude_scenario_a():
    """Spec §5.4: with known parameters, P (k_sz = -0.1) and L (k_sz = 1) fly the attitude of
    L (k_sz = 0.1) to 0.001 deg; the altitude differs by at most 0.025 m."""
    from refswarm.dynamics.integrate import simulate
    from refswarm.missions.reproduce.ch3_setups import example_loop

    runs = {}
    for conv, ksz in (("L", 0.1), ("P", -0.1), ("L", 1.0)):
        loop = example_loop(False, convention=conv, k_sz=ksz)
        runs[(conv, ksz)] = simulate(loop.rhs, loop.z0, 2.0, 1e-3, every=10).x
    base = runs[("L", 0.1)]
    for key in (("P", -0.1), ("L", 1.0)):
        other = runs[key]
        assert np.degrees(np.abs(other[:, 3:6] - base[:, 3:6])).max() < 1e-3
        assert np.abs(other[:, 2] - base[:, 2]).max() < 0.025


def test_scenario_b_with_perturbed_initial_estimates():
    """Theta(0) = (0.8 Theta_1^*, 1.2 Theta_2^*): docs/ch03-quadrotor.md §5.4 observed 0.086 deg / 0.037 m."""
    from scipy.integrate import solve_ivp

    from refswarm.missions.reproduce.ch3_setups import example_loop

    loop = example_loop(True, theta_scale=(0.8, 1.2))
    t = np.linspace(0.0, 3.0, 301)
    sol = solve_ivp(loop.rhs, (0, 3.0), loop.z0, rtol=1e-6, atol=1e-8, max_step=1e-3, t_eval=t)
    assert sol.status == 0
    z = sol.y.T
    xd = np.array([desired(tt)[0] for tt in t])
    att = np.degrees(np.abs(z[:, 3:6] - xd[:, :3]).max(axis=1))
    ez = np.abs(z[:, 2] - xd[:, 3])
    assert att[t >= 1.3].max() < 1.0
    assert att[t >= 2.0].max() < 0.25
    assert ez[t >= 2.0].max() < 0.15
    ctrl = loop.controller
    th1s, th2s = theta_star(loop.plant.params, 0.1)
    d2 = [np.linalg.norm(r[16:][ctrl.i_th2].reshape(4, 12) - th2s) for r in z]
    assert max(d2) < 1.0


@pytest.mark.slow
def test_scenario_b_estimates_bounded_over_60_s():
    """Theorem 3.3.1 claims uniform ultimate boundedness, not convergence: over 60 s of the
    Section 3.4 example (Scenario B, RK45) the estimates drift slowly and stay bounded, and the
    tracking errors stay at their 10 s level.  (Fixed-step RK4 at 1 ms diverges at t = 14 s
    here: the adaptive mode stiffens slowly; RK45's work per second grows about 35 % in 60 s.)"""
    from scipy.integrate import solve_ivp

    from refswarm.missions.reproduce.ch3_setups import example_loop

    loop = example_loop(True)
    t = np.linspace(0.0, 60.0, 1201)
    sol = solve_ivp(loop.rhs, (0, 60.0), loop.z0, rtol=1e-6, atol=1e-8, max_step=1e-3, t_eval=t)
    assert sol.status == 0
    z = sol.y.T
    ctrl = loop.controller
    th1s, th2s = theta_star(loop.plant.params, 0.1)
    d1 = np.linalg.norm(z[:, 16:][:, ctrl.i_th1].reshape(-1, 4, 8) - th1s, axis=(1, 2))
    d2 = np.linalg.norm(z[:, 16:][:, ctrl.i_th2].reshape(-1, 4, 12) - th2s, axis=(1, 2))
    assert d1.max() < 60.0 and d2.max() < 0.2  # observed 52.6 and 0.104
    assert abs(d1[-1] - d1[t == 10.0][0]) < 5.0  # observed drift 43.7 -> 42.5 in 50 s
    xd = np.array([desired(tt)[0] for tt in t])
    att = np.degrees(np.abs(z[:, 3:6] - xd[:, :3]).max(axis=1))
    ez = np.abs(z[:, 2] - xd[:, 3])
    assert att[t >= 2.0].max() < 0.1  # observed 0.045
    assert ez[t >= 2.0].max() < 0.1  # observed 0.047
