"""SOFT and REG criteria of spec ch07-09 on shortened horizons (profile R1).

The horizons are cut to the first window each criterion needs (the full runs are the
``refswarm reproduce ch7-*/ch8-*/ch9-*`` names); steps are the reproduction steps or, where
marked, a coarser step whose results agree with the finer one to the stated tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from refswarm.dynamics.integrate import simulate
from refswarm.dynamics.nonaffine_examples import ThreeState
from refswarm.missions.reproduce import ch7_9_setups as S

R2D = 180.0 / np.pi


def _sup(a, t, t_min, t_max=np.inf):
    sel = (t >= t_min) & (t <= t_max)
    return np.max(np.abs(a[sel]), axis=0)


def _est(res):
    L = res.log
    return np.hstack([L["xhat1"], L["xhat2"] if "xhat2" in L else L["v"]])


@pytest.fixture(scope="module")
def ex741():
    st = S.ch7_ex1(h=2e-4)
    return st, S.run(st, 2.5)


def test_ac741_c_e_estimator_and_observation(ex741):
    st, res = ex741
    t = res.t
    assert _sup(res.log["eps"], t, 0.5)[0] < 0.38  # AC-7.4.1-c
    e = res.x - _est(res)
    assert _sup(e[:, 1], t, 1.0) <= 0.1  # AC-7.4.1-e
    assert _sup(e[:, 0], t, 1.0) <= 0.05
    assert 3.0 <= res.log["xhat2"].max() <= 4.0


def test_ac741_d_f_bound_set_D(ex741):
    st, res = ex741
    t, V = res.t, res.log["V"].ravel()
    d = st.ctrl.d
    assert V[t >= 1].max() <= 0.019  # AC-7.4.1-d, printed level
    eps = _sup(res.log["eps"], t, 0.5)[0]
    assert V[t >= 1].max() <= 3 * eps**2 * d.lambda_M  # AC-7.0 / D-20 measured level
    bad = np.nonzero(V > d.bound(0.38))[0]
    t_enter = t[bad[-1] + 1]
    assert t_enter == pytest.approx(0.19, abs=0.05)  # AC-7.4.1-f REG
    assert V[t > 2].max() < 1e-3
    assert res.log["e2"][0, 0] == pytest.approx(-19.28, abs=0.01)  # AC-7.4.1-g INFO value


def test_ac742b_plant_axes_exponent_3_and_not_2():
    def traj(exponent):
        plant = ThreeState(exponent)
        return simulate(lambda t, x: plant.rhs(x), [2.0, 2.0, -1.0], 10.0, 1e-3, every=10).x

    x3, x2 = traj(3), traj(2)
    assert x3[:, 0].min() >= -1.0 - 0.15 and x3[:, 0].max() <= 2.0 + 1e-9
    assert x3[:, 1].min() >= -4.0 and x3[:, 1].max() <= 2.0 + 0.05
    assert np.abs(x3[:, 2]).max() <= 1.5
    assert x2[-1, 1] < -20.0  # the printed square drifts to about -23.5


def test_ac742c_observation_example_742():
    st = S.ch7_ex2(h=2e-4)
    res = S.run(st, 1.6)
    e = res.x - _est(res)
    assert _sup(e[:, 2], res.t, 1.0) <= 0.1
    assert np.max(_sup(e[:, :2], res.t, 1.0)) <= 0.01


def test_a18_printed_sign_converges_to_an_equivalent_angle():
    # Finding (departs from spec 2.5): with the printed "-" sign of (7.44) xhat2 does not fail,
    # it converges to x2 + 2 pi -- f1 depends on x2 only through sin/cos, so x2 is observable
    # modulo 2 pi only and both values are the same output.
    st = S.ch7_ex2(exponent=3, printed_sign=True, h=2e-4)
    res = S.run(st, 1.2)
    e = (res.x - _est(res))[:, 2]
    sel = res.t >= 1.0
    assert np.min(np.abs(e[sel])) > 6.0
    wrapped = e - 2 * np.pi * np.round(e / (2 * np.pi))
    assert np.max(np.abs(wrapped[sel])) < 0.1


@pytest.fixture(scope="module")
def heli_obs():
    return S.run(S.ch7_ex3(), 7.0)


def test_ac743_b_c_helicopter_observer(heli_obs):
    res = heli_obs
    e = (res.x - _est(res)) * R2D
    assert np.max(_sup(e[:, 3:], res.t, 5.0)) <= 0.5  # AC-7.4.3-b
    assert np.max(_sup(e[:, :3], res.t, 5.0)) <= 0.05
    assert np.max(_sup(e[:, 3:], res.t, 2.0)) <= 0.05  # AC-7.4.3-c REG
    assert np.abs(res.x[:, 1]).max() * R2D < 60.0


@pytest.mark.slow
def test_ac75a_quantised_with_and_without_filter(heli_obs):
    ref = np.max(_sup((heli_obs.x - _est(heli_obs))[:, 3:] * R2D, heli_obs.t, 5.0))
    errs = {}
    for smoothing in (True, False):
        res = S.run(S.ch7_ex3(quantised=True, smoothing=smoothing), 7.0)
        errs[smoothing] = np.max(_sup((res.x - _est(res))[:, 3:] * R2D, res.t, 5.0))
    assert errs[True] <= 3 * ref + 0.5
    assert errs[False] > errs[True]


@pytest.mark.slow
def test_ac851b_tracking_and_observation_example_851():
    st = S.ch8_ex1(h=5e-4)  # agrees with h = 2e-4 to < 1e-3 on these figures
    res = S.run(st, 6.5)
    t, L = res.t, res.log
    assert _sup(res.x[:, 0] - L["yd"][:, 0], t, 6.0) <= 0.05
    e = res.x - _est(res)
    assert _sup(e[:, 1], t, 2.0) <= 0.05
    assert _sup(e[:, 0], t, 2.0) <= 0.05
    assert np.abs(L["u"]).max() <= 5.0 + 1e-12
    assert 3.0 <= L["xhat2"].max() <= 4.0
    # AC-8.5.1-c REG (+-20 %): max_{t>2} |x2 - xhat2| = 0.0011, max_{t>2} |y - xhat1| = 0.013
    assert _sup(e[:, 1], t, 2.0) <= 0.0011 * 1.2
    assert _sup(e[:, 0], t, 2.0) <= 0.013 * 1.2


@pytest.mark.slow
def test_ac853b_helicopter_output_feedback():
    res = S.run(S.ch8_ex3(h=2e-3), 10.2)  # h = 2 ms: same figures as 1 ms to < 10 %
    t, L = res.t, res.log
    assert np.max(_sup((res.x[:, :2] - L["yd"]) * R2D, t, 10.0)) <= 0.1
    assert np.max(_sup((res.x - _est(res))[:, 3:] * R2D, t, 5.0)) <= 0.5
    assert np.max(_sup(L["u"], t, 0.5)) <= 30.0


@pytest.fixture(scope="module")
def ex951():
    st = S.ch9_ex1(h=5e-4)
    return st, S.run(st, 6.2)


def test_ac951b_nominal_plant(ex951):
    res = ex951[1]
    t, L = res.t, res.log
    assert _sup(res.x[:, 0] - L["yd"][:, 0], t, 6.0) <= 0.05
    assert _sup(res.x[:, 0] - L["xhat1"][:, 0], t, 2.0) <= 0.01


def test_ac951c_exponential_after_saturation_example_951(ex951):
    """HARD AC-9.5.1-c / AC-9.0: after the last saturated sample (e1t, e2t) follow the linear
    Corollary 9.4.1 error dynamics exactly (exponential decay)."""
    st, res = ex951
    u = res.log["u"][:, 0]
    sat = np.nonzero(np.abs(u) >= 5.0 - 1e-12)[0]
    assert sat.size > 0, "Example 9.5.1 saturates at first (Fig. 9.1)"
    k0 = sat[-1] + 2
    assert res.t[k0] < 3.5
    A = _closed_loop_matrix(st.ctrl.tr)
    E = np.hstack([res.log["e1t"], res.log["e2t"]])
    pred = np.array([expm(A * (tt - res.t[k0])) @ E[k0] for tt in res.t[k0:]])
    scale = np.max(np.abs(E[k0]))
    assert np.max(np.abs(pred - E[k0:])) < 1e-3 * scale + 1e-9
    assert abs(E[-1, 0]) < abs(E[k0, 0]) * np.exp(-1.0 * (res.t[-1] - res.t[k0])) + 1e-6


def _closed_loop_matrix(tr):
    m = tr.A1t.shape[0]
    Lb = np.eye(m)[m - tr.A2t.shape[0] :]
    return np.block([[tr.A1t, -Lb.T], [np.linalg.solve(tr.P2t, Lb @ tr.P1t), tr.A2t]])


@pytest.mark.slow
def test_ac953b_helicopter_predictor():
    res = S.run(S.ch9_ex3(h=2e-3), 10.2)
    t, L = res.t, res.log
    assert np.max(_sup((res.x[:, :2] - L["yd"]) * R2D, t, 10.0)) <= 0.1
    u = L["u"][t >= 0.5]
    assert u.min() >= -2.0 and u.max() <= 25.0
    assert -2.0 <= res.x[:, 0].min() * R2D and res.x[:, 0].max() * R2D <= 6.0
