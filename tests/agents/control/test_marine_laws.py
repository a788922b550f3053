"""Chapter 5-6 tracking laws on SQUID-2 (spec ch04-06 §9, AC-A*, AC-B*, AC-C*).

Full-horizon runs use RK4 at h = 2 ms, as the reproductions do, and share their simulations
(``run_case`` caches them per process); the spec's 1 ms gives the same Sec. 6.4 circle to four
digits (``benchmarks/marine_rtf.py`` prints the difference: 5.1e-4 on a state of size 10).
"""

import math

import numpy as np
import pytest

from refswarm.agents.control.marine_common import ReferenceParams, geometry, phi2
from refswarm.agents.marine_loop import CirclePath
from refswarm.dynamics.marine import MarineVehicle, squid2
from refswarm.missions.reproduce.ch5_6 import (
    H_DIRECT,
    H,
    _columns,
    chapter5_loop,
    dsc_loop,
    indirect_loop,
    run_case,
)


def _win(tr, t0, t1=math.inf):
    return (tr.t >= t0 - 1e-9) & (tr.t <= t1 + 1e-9)


def _law_excess(tr, path="circle", **kw):
    """Largest relative excess over tau_max of the law's OWN command at every saturated sample.

    The clip acts through the reference input (docs/ch05-06-marine.md §9.6): the law evaluated again at the
    logged reshaped ``r_s`` must produce the clipped command itself, not merely be clipped.
    """
    law = indirect_loop(path, **kw).controller
    t1, t2 = law.gains.tau_max
    o, worst = tr.outputs, -1.0
    sat = np.flatnonzero(o["saturated"][:, 0] == 1.0)
    assert sat.size, "the limits were not exercised"
    for k in sat:
        z = tr.x[k].tolist()
        rs = (o["rs1"][k, 0], o["rs2"][k, 0])
        own = law.control(tr.t[k], z[0:6], z[6:10], rs, z[10:], True)[5]
        worst = max(worst, abs(own["tau1_star"]) / t1 - 1.0, abs(own["tau2_star"]) / t2 - 1.0)
    return worst


def test_q2des_derivative_and_error_kinematics_match_finite_differences():
    """(5.14) with the restored minus sign (AMB-6) and d/dt[e_d cos b, e_d sin b] = q2."""
    p = squid2(1.0)
    veh = MarineVehicle(p)
    ref = ReferenceParams(0.7, 1.2)
    rng = np.random.default_rng(5)
    a, g1 = 0.2, 10.0
    for _ in range(4):
        x = np.concatenate([rng.normal(size=2), [rng.normal()], rng.normal(size=3) * 0.5])
        xr = np.concatenate([rng.normal(size=2) * 2, rng.normal(size=2)])
        tau = rng.normal(size=2) * 5
        rs = (0.3, -0.2)
        dx = veh.derivative(x, tau)
        w2, z2 = ref.omega0**2, 2 * ref.zeta * ref.omega0
        dxr = np.array(
            [
                xr[2],
                xr[3],
                -w2 * xr[0] - z2 * xr[2] + w2 * rs[0],
                -w2 * xr[1] - z2 * xr[3] + w2 * rs[1],
            ]
        )
        gm = geometry(*x, list(xr), rs, ref, a, g1)
        eps = 1e-6

        def at(s, x=x, xr=xr, dx=dx, dxr=dxr, rs=rs):
            return geometry(*(x + s * dx), list(xr + s * dxr), rs, ref, a, g1)

        gp, gmn = at(eps), at(-eps)
        dq = np.array([gp.q2d1 - gmn.q2d1, gp.q2d2 - gmn.q2d2]) / (2 * eps)
        np.testing.assert_allclose(-np.array(phi2(gm, g1, gm.q1, gm.q2)), dq, rtol=1e-6, atol=1e-7)
        dp = np.array([gp.ed * gp.cb - gmn.ed * gmn.cb, gp.ed * gp.sb - gmn.ed * gmn.sb]) / (
            2 * eps
        )
        np.testing.assert_allclose(dp, [gm.q1, gm.q2], rtol=1e-6, atol=1e-7)


# --- Section 6.4, Algorithm C ----------------------------------------------------------


@pytest.fixture(scope="module")
def c_circle():
    return run_case("indirect", 60.0, H, 25, path="circle")


def test_indirect_circle_initial_errors(c_circle):  # AC-C1
    o = c_circle.outputs
    assert o["e_d"][0, 0] == pytest.approx(1.2, abs=1e-3)
    assert o["beta"][0, 0] == pytest.approx(-math.pi / 4, abs=1e-3)
    assert o["e2_hat1"][0, 0] == pytest.approx(6.728, abs=1e-3)
    assert o["e2_hat2"][0, 0] == pytest.approx(-12.728, abs=1e-3)


def test_indirect_circle_converges_bow_first_nonsingular(c_circle):  # AC-C2..C5, C7
    tr, o = c_circle, c_circle.outputs
    assert tr.diverged is None
    w20, w40 = _win(tr, 20.0), _win(tr, 40.0, 60.0)
    e2n = np.hypot(o["e2_hat1"][:, 0], o["e2_hat2"][:, 0])
    assert np.abs(o["e_d"][w20, 0] - 0.2).max() < 0.02
    assert np.abs(o["beta"][w20, 0]).max() < 0.02
    assert e2n[w20].max() < 0.05
    assert abs(o["e_d"][-1, 0] - 0.2) < 1e-3 and abs(o["beta"][-1, 0]) < 1e-3
    assert e2n[-1] < 1e-2 and o["e_nu"][-1, 0] < 1e-2
    assert o["lambda1"].max() < 0 and o["lambda2"].max() < 0  # AC-C3
    for k in ("theta21", "theta22", "theta23"):
        assert o[k].min() >= 1e-3 - 1e-9
    assert tr.x[_win(tr, 10.0), 3].min() > 0.8  # AC-C4
    assert np.all((o["tau1"][w40, 0] >= 15.3) & (o["tau1"][w40, 0] <= 16.3))  # AC-C5
    assert np.all((np.abs(o["tau2"][w40, 0]) >= 3.0) & (np.abs(o["tau2"][w40, 0]) <= 3.6))
    assert np.all(np.abs(tr.x[w40, 3] - 1.0) <= 0.05)
    assert np.all((np.abs(tr.x[w40, 5]) >= 0.095) & (np.abs(tr.x[w40, 5]) <= 0.105))
    assert _law_excess(tr) <= 1e-9  # AC-C7 on the law's own command (round-off: 1e-14)
    assert o["saturated"][:, 0].max() == 1.0  # the limits were exercised
    # the text's "u > 0 throughout" is not met: a short stern-way dip at the start (spec AC-C4)
    assert -0.3 < tr.x[:, 3].min() < 0.0


def test_indirect_closed_loop_identity_644_holds_while_saturated():  # AC-C6
    h = 1e-4
    tr = indirect_loop("circle").run(0.3, h, every=1)
    o = tr.outputs
    assert o["saturated"][:, 0].mean() > 0.5
    for i in (1, 2):
        e = o[f"e2_hat{i}"][:, 0]
        fd = (e[2:] - e[:-2]) / (2 * h)
        assert np.abs(fd - o[f"e2h_dot_cl{i}"][1:-1, 0]).max() < 1e-3


@pytest.mark.parametrize(
    "option", [{"projection": "ball"}, {"projection": "none"}, {"tau_max": None}]
)
def test_indirect_documented_failures(option):  # AC-C8
    tr = run_case("indirect", 3.0, 1e-3, 10, path="circle", **option)
    assert tr.diverged is not None and tr.diverged.t < 3.0
    first_bad = np.flatnonzero(
        (tr.outputs["lambda1"][:, 0] >= 0) | (tr.outputs["lambda2"][:, 0] >= 0)
    )
    assert first_bad.size and tr.t[first_bad[0]] < 0.5  # B_e Theta2 loses its sign early


def test_indirect_eight_initial_error_and_a03_smooth():  # AC-C9, AC-C11
    tr = indirect_loop("eight", a=0.2).run(H, H)
    assert tr.outputs["e2_hat1"][0, 0] == pytest.approx(12.0, abs=1e-9)
    assert abs(tr.outputs["e2_hat2"][0, 0]) < 1e-9
    b = run_case("indirect", 60.0, H, 25, path="eight", a=0.3, tau_max=(35.0, 15.0))
    o = b.outputs
    w = _win(b, 40.0, 60.0)
    assert b.diverged is None
    assert np.abs(o["e_d"][w, 0] - 0.3).max() < 0.005 and np.abs(o["beta"][w, 0]).max() < 0.01
    assert b.x[:, 3].min() >= -1e-9
    assert _law_excess(b, "eight", a=0.3, tau_max=(35.0, 15.0)) <= 1e-9  # own command
    assert -15 <= o["tau1"].min()


def test_indirect_eight_a02_enters_saturated_oscillation():  # docs/ch05-06-marine.md §9.5 deviation
    tr = run_case("indirect", 60.0, H, 25, path="eight", a=0.2)
    o = tr.outputs
    w = _win(tr, 20.0)
    assert tr.diverged is None
    assert np.abs(o["e_d"][w, 0] - 0.2).max() < 0.02  # distance still held ...
    assert tr.x[w, 3].min() < -0.3  # ... but the vehicle backs up (AC-C10's u > 0 fails)
    assert np.abs(tr.x[w, 5]).max() > 1.0
    assert o["saturated"][w, 0].mean() > 0.3


def test_indirect_eight_literal_hats_meet_the_open_target():
    """AC-C10 (open in the spec) holds at a = 0.2 with the literal reading of AMB-17
    (``r S phi0(nu_hat)`` and ``phi2`` along ``phi0(nu_hat)``), not with the exact one."""
    tr = run_case("indirect", 60.0, H, 25, path="eight", a=0.2, variant="literal")
    o = tr.outputs
    w = _win(tr, 40.0, 60.0)
    assert tr.diverged is None
    assert np.abs(o["e_d"][w, 0] - 0.2).max() < 0.02 and np.abs(o["beta"][w, 0]).max() < 0.1
    assert tr.x[w, 3].min() > 0 and tr.x[:, 3].min() >= -1e-9
    assert _law_excess(tr, "eight", a=0.2, variant="literal") <= 1e-9  # the law's own command


def test_trajectory_columns():
    tr = indirect_loop("circle").run(0.1, 1e-3, every=10)
    cols = _columns(tr)
    for k in "t x y psi u v r x_d y_d e_d beta tau1 tau2 u_hat theta21 theta22 theta23".split():
        assert k in cols and cols[k].shape == tr.t.shape


# --- Section 6.2, Algorithm A ----------------------------------------------------------


def test_direct_circle_matches_figure_61_behaviour():  # AC-A1..A4
    tr = run_case("direct", 120.0, H_DIRECT, 25, path="circle")
    o = tr.outputs
    assert tr.diverged is None
    assert abs(o["e_d"][-1, 0] - 2.25) < 0.05 and abs(o["beta"][-1, 0]) < 0.05
    assert tr.x[:, 3].min() >= -1e-9
    assert np.all(np.abs(tr.x[_win(tr, 100.0), 3] - 0.5) < 0.05)
    peak = max(o["tau1"].max(), o["tau2"].max())
    assert 60 <= peak <= 95 and min(o["tau1"].min(), o["tau2"].min()) >= -10
    assert np.abs(tr.x[:, 10:]).max() < 1e4 and abs(o["Theta1"][-1, 0] - 200) < 50


def test_direct_literal_lambda_diverges():  # AC-A5
    tr = run_case("direct", 1.0, H_DIRECT, 10, path="circle", lam=1.0)
    assert tr.diverged is not None and tr.diverged.t < 1.0


# --- Section 6.3, Algorithm B (DSC) ----------------------------------------------------


def test_dsc_initial_errors_vanish():  # AC-B1
    tr = dsc_loop().run(H, H)
    o = tr.outputs
    assert o["e_d"][0, 0] == pytest.approx(0.6, abs=1e-12)
    for k in ("beta", "e21", "e22", "chi1", "chi2"):
        assert abs(o[k][0, 0]) < 1e-12


def test_known_dsc_converges_stern_first_below_a_s():  # AC-B2
    tr = run_case("dsc", 70.0, H, 25, a=0.15, known=True)
    o = tr.outputs
    assert tr.diverged is None
    assert abs(o["e_d"][-1, 0] - 0.15) < 1e-3 and abs(o["beta"][-1, 0]) < 1e-3
    assert tr.x[-1, 3] == pytest.approx(-0.96, abs=0.02)
    assert o["tau1"][-1, 0] == pytest.approx(-16.6, abs=0.3)


@pytest.mark.parametrize("T", [0.1, 1.0, 5.0])
def test_known_dsc_fails_above_a_s(
    T,
):  # AC-B3: the structural instability of docs/ch05-06-marine.md §7.2
    tr = run_case("dsc", 70.0, H, 25, a=0.6, known=True, T=T)
    o = tr.outputs
    failed = tr.diverged is not None or (
        abs(o["e_d"][-1, 0] - 0.6) > 0.05 or abs(o["beta"][-1, 0]) > 0.05
    )
    assert failed


# --- Chapter 5 law (5.17) -------------------------------------------------------------


def test_chapter5_law_bow_first_above_a_s_and_singular_with_ch5_placement():
    tr = chapter5_loop(a=0.3, placement="6.4").run(40.0, H, every=50)
    o = tr.outputs
    assert tr.diverged is None
    assert abs(o["e_d"][-1, 0] - 0.3) < 1e-3 and abs(o["beta"][-1, 0]) < 1e-3
    assert tr.x[-1, 3] > 0.9  # bow-first
    sing = chapter5_loop(a=0.2, placement="ch5").run(5.0, 1e-3, every=10)
    assert (
        sing.diverged is not None and 1.0 < sing.diverged.t < 4.0
    )  # docs/ch05-06-marine.md §12.4: ~2.6 s


def test_circle_path_derivatives():
    c = CirclePath(radius=10.0, speed=1.0)
    eps = 1e-6
    p0, pp, pm = c(1.0), c(1.0 + eps), c(1.0 - eps)
    for i in range(4):
        assert (pp[i] - pm[i]) / (2 * eps) == pytest.approx(p0[i + 2], rel=1e-6, abs=1e-8)
