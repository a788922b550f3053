"""HARD design-number criteria of spec ch07-09 (AC-5, AC-7.4.x-a/b, AC-8.5.x-a, AC-9.5.x-a)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from refswarm.agents.control.observers.output_feedback import TrackingDesign
from refswarm.agents.control.observers.riccati import (
    RiccatiError,
    bound_lambda,
    lyapunov,
    residual,
    riccati_like,
)
from refswarm.dynamics import helicopter3dof as heli
from refswarm.dynamics.nonaffine_examples import Oscillator, ThreeStateInput
from refswarm.missions.reproduce import ch7_9_setups as S

# (A, Sigma, Q) -> (P_min, P_max): every "Computed" entry of spec section 5 (AC-5).
TABLE = [
    ((-10.0, 1.0, 10.0), (0.513167, 19.4868)),  # 7.4.1 p1, 7.4.2 P1, 8.5.1, 9.5.x p1o
    ((-100.0, -10.0, 80.0), (0.552786, 1.44721)),  # 7.4.1 p2
    ((-30.0, -10.0, 8.0), (0.2, 0.4)),  # 7.4.2 P2
    ((-4.0, 1.0, 12.0), (2.0, 6.0)),  # 7.4.3 P1
    ((-40.0, -4.0, 40.0), (0.563508, 4.43649)),  # 7.4.3 P2 = 2.5 + sqrt(15)/2
    ((-35.0, 1.0, 35.0), (0.503623, 69.4964)),  # 8.5.2 P1o
    ((-500.0, -35.0, 160.0), (0.218466, 0.597860)),  # 8.5.2 P2o
    ((-20.0, 1.0, 20.0), (0.506411, None)),  # 8.5.3 / 9.5.3 P1o ch. 1
    ((-200.0, -20.0, 80.0), (0.276393, None)),  # 8.5.3 P2o ch. 1
    ((-100.0, -10.0, 60.0), (0.367544, None)),  # 8.5.3 P2o ch. 2-3
    ((-20.0, -10.0, 3.0), (0.1, 0.3)),  # 9.5.1 / 9.5.2 p2o
    ((-40.0, -20.0, 3.0), (0.05, 0.15)),  # 9.5.3 P2o ch. 1
]


@pytest.mark.parametrize(("args", "roots"), TABLE)
def test_ac5_riccati_roots(args, roots):
    r = riccati_like(*args)
    assert r.p_min[0, 0] == pytest.approx(roots[0], rel=1e-5)
    if roots[1] is not None:
        assert r.p_max[0, 0] == pytest.approx(roots[1], rel=1e-5)
    for P in (r.p_min, r.p_max):
        assert residual(*args, P) < 1e-9
        assert P[0, 0] > 0


def test_matrix_riccati_matches_scalar_channels_and_residual():
    A = -np.diag([20.0, 10.0, 10.0])
    r2 = riccati_like(10 * A, A, np.diag([80.0, 60, 60]))
    assert np.diag(r2.p_min) == pytest.approx([0.276393, 0.367544, 0.367544], rel=1e-5)
    # a non-diagonal case: both roots solve the equation and differ
    A = np.array([[-3.0, 1.0], [0.0, -4.0]])
    Sg = np.array([[1.0, 0.2], [0.0, 1.0]])
    r = riccati_like(A, Sg, np.eye(2))
    for P in (r.p_min, r.p_max):
        assert residual(A, Sg, np.eye(2), P) < 1e-9
        assert np.all(np.linalg.eigvalsh(P) > 0)
    assert np.all(np.linalg.eigvalsh(r.p_max - r.p_min) > 0)


def test_imaginary_axis_eigenvalue_is_rejected():
    # q1 >= a1^2 violates (7.17) (spec 1.1: strict inequality)
    with pytest.raises(RiccatiError):
        riccati_like(-10.0, 1.0, 100.0)
    with pytest.raises(RiccatiError):
        riccati_like(-10.0, 1.0, 150.0)


def test_ac741a_design_numbers_and_bound():
    d = S.design_7_4_1()
    assert d.P1[0, 0] == pytest.approx(0.51317, abs=1e-5)
    assert d.P2[0, 0] == pytest.approx(0.55279, abs=1e-5)
    assert d.lambda_M == pytest.approx(0.0513, abs=1e-4)
    assert d.bound(0.38) == pytest.approx(0.0195, abs=1e-4)
    # the theorem's reading ||eps|| <= sqrt(eps/3)
    assert d.bound(3 * 0.38**2) == pytest.approx(0.0222, abs=1e-4)


def test_ac741b_w2_positive():
    osc = Oscillator()
    X1, X2 = np.meshgrid(np.linspace(-15, 15, 301), np.linspace(-3, 3, 1201))
    grid_min = osc.w2(X1, X2).min()
    res = minimize(lambda v: osc.w2(v[0], v[1]), x0=[np.pi + 0.31, -0.31], method="Nelder-Mead")
    assert grid_min > 0.0
    assert res.fun == pytest.approx(0.2436, abs=5e-4)
    assert grid_min >= res.fun - 1e-6


def test_ac742a_gains_detW2_q1bar():
    d = S.design_7_4_2()
    assert np.diag(d.P1) == pytest.approx([0.5132, 0.5132], abs=1e-4)
    assert np.diag(d.P2) == pytest.approx([0.2, 0.2], abs=1e-9)
    assert np.diag(d.D) == pytest.approx([-292.30, -292.30], abs=0.01)
    q1bar = d.Q1 - d.K - d.K.T
    assert np.all(np.linalg.eigvalsh(q1bar) > 0)
    assert d.lambda_M == pytest.approx(0.025, abs=1e-6)
    model = S.three_state_model()
    for x2 in np.linspace(-6, 6, 25):
        W2 = np.hstack([model.W2s(None, [x2], 0), model.Wa(None, [x2], 0)])
        assert np.linalg.det(W2) == pytest.approx(9.0)


def test_ac743a_helicopter_roots_W1_and_kinematics():
    dmax, dmin = S.design_7_4_3("max"), S.design_7_4_3("min")
    assert np.diag(dmax.P1) == pytest.approx([6.0] * 3, abs=1e-9)
    assert np.diag(dmax.P2) == pytest.approx([2.5 + math.sqrt(15) / 2] * 3, abs=1e-9)
    assert np.diag(dmin.P1) == pytest.approx([2.0] * 3, abs=1e-9)
    assert np.diag(dmin.P2) == pytest.approx([0.56351] * 3, abs=1e-5)
    assert dmax.lambda_M == pytest.approx(0.5)
    rng = np.random.default_rng(3)
    for _ in range(10):
        eta = rng.uniform([-0.6, -1.0, -3], [0.6, 1.0, 3])
        nu = rng.normal(size=3)
        assert heli.J(eta) @ heli.J_inv(eta) == pytest.approx(np.eye(3), abs=1e-12)
        fd = np.empty((3, 3))
        for j in range(3):
            dv = np.zeros(3)
            dv[j] = 1e-6
            fd[:, j] = (heli.J(eta + dv) @ nu - heli.J(eta - dv) @ nu) / 2e-6
        assert heli.W1(eta, nu) == pytest.approx(fd, abs=1e-6)


def test_ac851a_and_ac951a_tracking_gains():
    tr = TrackingDesign(A1t=-5.0, A2t=-1.0, Q1t=5.0, Q2t=1.0)
    assert (tr.P1t[0, 0], tr.P2t[0, 0]) == pytest.approx((0.5, 0.5))
    assert tr.lambda_Nt == pytest.approx(0.5)
    st = S.ch8_ex1(h=1e-3)
    assert st.ctrl.d.P1[0, 0] == pytest.approx(0.5132, abs=1e-4)
    assert st.ctrl.d.P2[0, 0] == pytest.approx(0.5528, abs=1e-4)
    st9 = S.ch9_ex1(h=1e-3)
    assert st9.ctrl.d.P1[0, 0] == pytest.approx(0.51317, abs=1e-5)
    assert st9.ctrl.d.P2[0, 0] == pytest.approx(0.1, abs=1e-9)
    assert (st9.ctrl.tr.P1t[0, 0], st9.ctrl.tr.P2t[0, 0]) == pytest.approx((0.5, 0.5))


def test_ac852a_gains_and_input_direction():
    st = S.ch8_ex2(h=1e-3)
    d, tr = st.ctrl.d, st.ctrl.tr
    assert np.diag(d.P1) == pytest.approx([0.5036] * 2, abs=1e-4)
    assert np.diag(d.P2) == pytest.approx([0.2185] * 2, abs=1e-4)
    assert np.diag(tr.P1t) == pytest.approx([0.5, 0.5])
    assert tr.P2t[0, 0] == pytest.approx(0.5)
    assert d.lambda_M == pytest.approx(0.01119, abs=1e-5)
    model = st.ctrl.mod
    x2 = np.linspace(-6, 6, 241)
    vals = [float((np.eye(2)[1:] @ model.base.W2s(None, [v], 0) @ model.B)[0, 0]) for v in x2]
    assert min(vals) >= 0.5 - 1e-12
    for v in x2[::20]:
        W2 = np.hstack([model.base.W2s(None, [v], 0), model.base.Wa(None, [v], 0)])
        assert abs(np.linalg.det(W2)) >= 0.5 - 1e-12
    # the extracted cos(x2^2) reading breaks the rank assumption
    assert ThreeStateInput("cos_x2sq").dh(x2).min() < -4.9


def test_ac853a_gains_J3_and_sign():
    st = S.ch8_ex3(h=1e-3)
    d = st.ctrl.d
    assert np.diag(d.P1) == pytest.approx([0.5064, 0.5132, 0.5132], abs=1e-4)
    assert np.diag(d.P2) == pytest.approx([0.2764, 0.3675, 0.3675], abs=1e-4)
    rng = np.random.default_rng(5)
    for _ in range(10):
        ph, th = rng.uniform(-0.6, 0.6), rng.uniform(-1.0, 1.0)
        eta = np.array([ph, th, 0.3])
        sp, cp, st_, ct = math.sin(ph), math.cos(ph), math.sin(th), math.cos(th)
        closed = np.array(
            [
                [1.0, math.tan(th) * sp * cp, -st_ * cp**2],
                [0.0, cp**2, math.sin(2 * ph) * ct / 2],
            ]
        )
        assert S.J3(eta) == pytest.approx(closed, abs=1e-12)
    BT = S.B_HELI.T @ heli.THETA2
    assert np.diag(BT) == pytest.approx([0.25, 0.575])
    assert np.all(np.linalg.eigvalsh(0.5 * (BT + BT.T)) > 0)
    # printed A2t = -I with Q2t = 5 I gives P2t = 2.5 I, not the printed I/2
    assert lyapunov(-np.eye(2), 5 * np.eye(2)) == pytest.approx(2.5 * np.eye(2))


def test_ac952a_ac953a_gains_and_B_of_y():
    st = S.ch9_ex2(h=1e-3)
    assert np.diag(st.ctrl.d.P1) == pytest.approx([0.5132] * 2, abs=1e-4)
    assert np.diag(st.ctrl.d.P2) == pytest.approx([0.1] * 2, abs=1e-9)
    assert np.diag(st.ctrl.tr.P1t) == pytest.approx([0.5, 0.5])
    st3 = S.ch9_ex3(h=1e-3)
    assert np.diag(st3.ctrl.d.P1) == pytest.approx([0.5064, 0.5132], abs=1e-4)
    assert np.diag(st3.ctrl.d.P2) == pytest.approx([0.05, 0.1], abs=1e-9)
    for ph, th in ((0.1, -0.4), (-0.3, 0.5)):
        eta = np.array([ph, th, 0.0])
        assert S.B_of_y(eta[:2], None, 0) == pytest.approx(S.J1(eta) @ np.diag([1.0, -1.0]))


def test_bound_lambda_needs_positive_q1bar():
    with pytest.raises(RiccatiError):
        bound_lambda(1.0, -1.0, 1.0, 1.0)
