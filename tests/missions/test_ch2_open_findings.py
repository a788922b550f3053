"""Pinned findings on the two Chapter 2 examples the spec's prototype could not reproduce.

The search behind these numbers (1471 case-E and 1757 spacecraft configurations, every one
recorded in ``benchmarks/results/ch2_open_search.csv``; the summary is
``benchmarks/results/ch2_open_findings.md``) is re-run by
``benchmarks/ch2_open_reproductions.py``; the finalists at the reference step h = 1e-3 are in
``benchmarks/results/ch2_open_finalists_h1e-3.txt``.  The tests below use the real closed loop
(``refswarm.missions.reproduce.ch2_setups``) at h = 2e-3 and shortened horizons to fit the time budget.
For these four configurations the 2e-3 screens and the 1e-3 finalists agree to 2-3 digits
(the comments quote the values) and the asserted bounds hold with margin at both steps.  They fix the *finding*, so a change of the controller that overturns it fails a
test on purpose.

Figure 2.6 (Example 2.5.1, case E, u_max = 0.53, du_max = 2): NOT reproduced.
  With the printed initial data, the closed loop is captured by a large limit cycle of the
  Lienard (Van der Pol-like) plant, period about 5 s instead of the 10 s of x_d, |x2| up to 3.6,
  while x still tracks the *modified* reference x_r1 (Theorem 2.4.1 guarantees e -> 0, nothing
  about x_r1 -> x_d).  This happens even with the true parameters as initial estimates, so no
  adaptation gain can cure it.  The algorithm does have a "close agreement" orbit (max error to
  x_d 0.30, phase lag 7 degrees, T_r = 0.1) but it is reached only from a start on x_d: the
  saturated loop is bistable and the printed start x(0) = [1, 1], x_r1(0) = 0 lies in the basin
  of the large cycle.

Figure 2.8 (Example 2.5.2, saturated, u_max = 1, du_max = 0.5): target reached, narrowly.
  ||x(20)||_inf <= 0.05 is reached with Gamma_1 = 0.1 I_15 and every other gain I (0.040 at
  h = 1e-3; best screened set 0.019).  It needs slow adaptation (Gamma_1 <= ~0.3, K_u <= ~1):
  the spec's proposed Gamma_1 = 10 I drifts to ||x|| ~ 1, and so does the loop started from the
  TRUE parameters, so the regulation is not the mechanism of Theorem 2.4.1 (which guarantees
  e -> 0 only).  Within the favourable region a factor-2 change of the gains typically gives
  ||x(20)|| between 0.04 and 0.12, so "<= 0.05" is a threshold inside the spread, not a margin.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from refswarm.agents.control.compensator import AdaptiveCompensator, CompensatorInitial
from refswarm.missions.reproduce import ch2_setups as S
from refswarm.missions.reproduce.ch2 import simulate, spacecraft_run

W = np.pi / 5.0
H = 2e-3


def _run(setup):
    """The closed loop, logged every 10 steps; the command before the clamp at every step."""
    run = simulate(setup, every=10)
    assert run.traj.diverged is None, run.traj.diverged
    return run


def _zero_crossing_period(t, x, t0):
    """Twice the mean spacing of the zero crossings of ``x`` after ``t0`` (both directions)."""
    m = t >= t0
    xs, ts = x[m], t[m]
    idx = np.where(np.signbit(xs[:-1]) != np.signbit(xs[1:]))[0]
    assert len(idx) >= 3, "fewer than three zero crossings"
    return float(2.0 * np.mean(np.diff(ts[idx])))


def _case_e_true_start_on_xd(horizon: float):
    """Case E with the true Theta* as initial estimates, started on the desired trajectory."""
    s = S.lienard("E", gains=dict(Tr=0.1, Gamma=1e-3, Ku=10.0), h=H, horizon=horizon)
    Th = (
        np.array([-3.0, -3.6, 1.0, 2.0]) / 3.0
    )  # Theta* for theta_ref = [-4, -1.6] (docs/ch02-saturation.md §4.1)
    T2 = np.zeros((2, 5))
    T2[1] = 3.0 * np.concatenate([-Th, [1.0]])
    ini = CompensatorInitial(
        xr1=np.array([0.0, W]),
        xr2=np.array([1.6 * W / 4.0]),  # x_r2,d(0) of §3.6
        u=np.array([-2.0 * W / 3.0]),  # the input that holds x on x_d at t = 0
        Theta1=np.concatenate([Th, [4.0 / 3.0, 0.0, 3.0]])[None, :],
        Theta_r=np.array([[4.0 / 3.0]]),
        Theta2=T2,
        Theta3=np.array([[0.0, 3.0]]),
    )
    ctrl = AdaptiveCompensator(s.controller.design, ini, s.controller.limits, variant="V1")
    return replace(s, controller=ctrl, x0=np.array([0.0, W]))


def test_case_e_printed_data_is_captured_by_the_plant_limit_cycle():
    """Fig. 2.6 not reproduced: proposed gains, printed initial data -> large 5-s limit cycle."""
    s = S.lienard("E", h=H, horizon=20.0)
    run = _run(s)
    tr = run.traj
    t, x = tr.t, tr.x[:, :2]
    sl = s.controller.slices
    xr1 = tr.x[:, 2 + sl["xr1"].start : 2 + sl["xr1"].stop]
    late = t >= 15.0
    xd1 = np.sin(W * t)
    # the limit cycle: |x2| up to 3.58 (h = 1e-3, 45 s; 3.57 over [15, 20] s here), period
    # 4.92 s, where x_d has |x2| <= 0.63 and period 10 s
    assert 3.2 < np.abs(x[late, 1]).max() < 4.0
    assert 4.5 < _zero_crossing_period(t, x[:, 0], 12.0) < 5.4
    assert np.abs(x[late, 0] - xd1[late]).max() > 2.0  # 2.35 at h = 1e-3
    # ... while Theorem 2.4.1's guarantee holds: x tracks the modified reference (0.020)
    assert np.abs(x - xr1)[t >= 17.0].max() < 0.05
    # and the limits are active and respected
    u = tr.outputs["u"][:, 0]
    assert run.limit_report()["saturation_violations"] == 0  # the command, before the clamp
    assert np.mean(np.abs(u[late]) >= 0.53 - 1e-9) > 0.3


def test_case_e_close_agreement_orbit_exists_but_only_from_a_start_on_xd():
    """The algorithm's own "close agreement" orbit (bistability): true Theta0, start on x_d."""
    run = _run(_case_e_true_start_on_xd(25.0))
    tr = run.traj
    t, x = tr.t, tr.x[:, :2]
    late = t >= 15.0  # one period of x_d
    e1 = x[late, 0] - np.sin(W * t[late])
    e2 = x[late, 1] - W * np.cos(W * t[late])
    # still settling over [15, 25] s: max |e1| 0.373, max |e2| 0.449, |x2| <= 1.014, period
    # 9.89 s; at h = 1e-3 over [35, 45] s of a 45-s run: 0.303, 0.364, 0.976, 9.98 s.  The
    # large cycle of the printed start has errors above 2 and |x2| above 3.2.
    assert np.abs(e1).max() < 0.42
    assert np.abs(e2).max() < 0.50
    assert np.abs(x[late, 1]).max() < 1.1
    assert 9.5 < _zero_crossing_period(t, x[:, 0], 8.0) < 10.5
    u = tr.outputs["u"][:, 0]
    assert run.limit_report()["saturation_violations"] == 0  # the command, before the clamp
    assert np.mean(np.abs(u[late]) >= 0.53 - 1e-9) > 0.2  # the constraint is active (39 %)


def test_spacecraft_saturated_regulates_with_slow_adaptation():
    """Fig. 2.8 target reached: Gamma_1 = 0.1 I_15, every other gain I (the reproduction's
    default; the run at h = 1e-3 is shared with the other Chapter 2 tests)."""
    run = spacecraft_run(True)
    assert run.setup.controller.design.Gamma1[0, 0] == 0.1
    x = run.x
    assert np.abs(x[-1]).max() <= 0.05  # 0.040
    # the Fig. 2.8 shapes: x1 decays from 0.4 and stays near or above 0, x2, x3 within the ticks
    assert x[:, 0].min() > -0.06
    assert x[:, 1].min() > -0.2 and x[:, 1].max() < 0.4
    assert x[:, 2].min() > -0.4 and x[:, 2].max() < 0.2
    u, du = run.u, run.du
    assert run.limit_report()["saturation_violations"] == 0  # the command, before the clamp
    assert np.abs(du).max() <= 0.5 + 1e-9
    assert np.abs(u).max() > 1.0 - 1e-9  # the amplitude limit is reached


def test_spacecraft_saturated_drifts_with_the_proposed_gains():
    """Failure mode of the spec's Gamma_1 = 10 I: the reference is dragged, ||x|| grows to ~1."""
    tr = _run(S.spacecraft(True, gains=S.SPACECRAFT_GAINS_SPEC, h=H, horizon=12.0)).traj
    t, x = tr.t, tr.x[:, :3]
    norm = np.abs(x).max(axis=1)
    # ||x|| grows monotonically from 0.4: 0.58 at 8 s, 0.77 at 12 s, 0.97 at 20 s (h = 1e-3)
    assert norm[-1] > 0.7 and norm[-1] > norm[np.argmin(np.abs(t - 8.0))] + 0.1
    assert x[-1, 2] < -0.7  # the drift is on x3 (and x1 never comes down: min x1 0.39)
    assert x[:, 0].min() > 0.3
