"""Chapter 2 examples against the acceptance criteria (docs/ch02-saturation.md §6.2-§6.5), tightened to what this
reproduction achieves (the spec prototype's values in brackets where they differ)."""

from dataclasses import replace

import numpy as np
import pytest

import refswarm.agents.control.compensator as compensator
from refswarm.agents.control.saturation import rk4_overshoot_bound
from refswarm.missions.reproduce import ch2_setups as setups
from refswarm.missions.reproduce.ch2 import (
    lienard_run,
    run_metrics,
    scalar_run,
    simulate,
    spacecraft_run,
)

TOL = 1e-9

CONSTRAINED = {
    "B": lambda: lienard_run("B"),
    "D": lambda: lienard_run("D"),
    "E": lambda: lienard_run("E"),
    "F1": lambda: lienard_run("F1"),
    "spacecraft-S": lambda: spacecraft_run(True),
    "scalar-amplitude": lambda: scalar_run(np.inf),
    "scalar-rate": lambda: scalar_run(3.0),
}
#: which bound each constrained case actually reaches (the limits must be exercised)
REACHES = {
    "B": ("rate",),
    "D": ("amplitude", "rate"),
    "E": ("amplitude", "rate"),
    "F1": ("rate",),
    "spacecraft-S": ("amplitude", "rate"),
    "scalar-amplitude": ("amplitude",),
    "scalar-rate": ("amplitude", "rate"),
}


#: the largest move of the post-step clamp, measured at h = 1e-3 (the bound: h du_max / 2)
CLAMP_MOVE = {"D": 8.8e-4, "E": 9.5e-4, "spacecraft-S": 2.2e-4, "scalar-rate": 8.9e-4}


@pytest.mark.parametrize("case", list(CONSTRAINED))
def test_limits_hold_at_every_step_before_the_clamp_and_are_reached(case):
    """Observed on the compensator's own command after each RK4 step, before the clamp."""
    run = CONSTRAINED[case]()
    lim = run.setup.controller.limits
    u, du = run.u, run.du
    rep = run.limit_report()
    assert rep["saturation_violations"] == 0
    assert rep["max_commanded_rate"] <= lim.du_max * (1 + TOL)
    assert rep["max_clamp_move"] <= rep["clamp_tolerance"]
    if case in CLAMP_MOVE:  # RK4 overshoots at the amplitude bound, by about the bound itself
        assert rep["clamp_tolerance"] == rk4_overshoot_bound(run.setup.h, lim.du_max)
        assert 0.5 * CLAMP_MOVE[case] < rep["max_clamp_move"] < 1.1 * CLAMP_MOVE[case]
    assert np.max(np.abs(du)) <= lim.du_max + TOL  # the sampled applied rate (stage 1)
    if "amplitude" in REACHES[case]:
        assert np.max(np.abs(u)) >= lim.u_max - TOL
    if "rate" in REACHES[case]:
        assert np.max(np.abs(du)) >= lim.du_max - TOL
    assert run.diverged_at is None
    Theta_r = run.xc[:, run.setup.controller.slices["Theta_r"]]
    m = run.setup.controller.m
    dets = np.abs(np.linalg.det(Theta_r.reshape(-1, m, m)))
    assert np.min(dets) > 1e-3  # L3: Theta_r stays clearly nonsingular


def test_a_broken_amplitude_limit_is_counted_before_the_clamp(monkeypatch):
    """sigma* enforcing 2 u_max: the clamped u stays in the box, the command does not."""
    rates = compensator.compensator_rates  # the compiled right-hand side, sigma* bound doubled

    def broken(xc, x, F, J, r_d, c, dims, u_max, du_max, dxc, out):
        rates(xc, x, F, J, r_d, c, dims, 2.0 * u_max, du_max, dxc, out)

    monkeypatch.setattr(compensator, "compensator_rates", broken)
    run = simulate(replace(setups.lienard("D"), horizon=3.0))
    rep = run.limit_report()
    assert np.max(np.abs(run.u)) <= 0.6  # what the old test looked at
    assert rep["saturation_violations"] > 1000  # measured 1940 of 3000 steps
    assert rep["max_clamp_move"] > 1.5 * rep["clamp_tolerance"]  # a full step h du_max: 2x


@pytest.mark.parametrize(
    "case", ["A", "C", "spacecraft-U"], ids=["lienard-A", "lienard-C", "spacecraft-U"]
)
def test_lyapunov_function_never_increases_in_unconstrained_runs(case):
    run = spacecraft_run(False) if case == "spacecraft-U" else lienard_run(case)
    V = run.lyapunov()
    assert np.max(np.diff(V)) <= 1e-9
    assert V[-1] < V[0]


def test_printed_theta2_weight_is_not_a_lyapunov_function():
    """Flag F5: with weight 1 on the Theta2 term, (2.50) rises along case C."""
    V1 = lienard_run("C").lyapunov(every=1, theta2_weight=1.0)
    assert np.max(np.diff(V1)) > 1e-6


@pytest.mark.parametrize("case", list(CONSTRAINED))
def test_lyapunov_function_bounded_by_its_initial_value_under_theorem_2_4_1(case):
    V = CONSTRAINED[case]().lyapunov(every=5)
    assert np.max(V) <= 1.001 * V[0]


# ---------------------------------------------------------------- Example 2.5.1
def test_case_A_regulation_without_limits():
    m = run_metrics(lienard_run("A"))
    assert m["max_norm_x_after_5s"] <= 0.015  # [0.0135]
    assert m["final_norm_x"] <= 1e-5  # [3e-6]
    assert m["min_x"][0] >= -0.005
    assert m["max_abs_u"] <= 2.9  # [2.79]
    assert m["max_abs_du"] > 10  # Fig. 2.2 plots 0.1 du: unconstrained rates of order 10-40


def test_case_B_regulation_with_limits():
    m = run_metrics(lienard_run("B"))
    assert m["max_norm_x_after_5s"] <= 0.05  # [0.046]
    assert m["final_norm_x"] <= 2e-5  # [1.2e-5]
    assert m["min_x"][0] >= -0.005 and m["min_x"][1] >= -0.8  # [0.000, -0.76]


def test_case_C_tracking_without_limits():
    m = run_metrics(lienard_run("C"))
    assert m["max_track_error_last_5s"] <= 0.04  # [0.034]
    assert m["max_ref_error_last_5s"] <= 1e-3  # spec: 0.01


def test_case_D_perfect_tracking_in_spite_of_the_constraint():
    m = run_metrics(lienard_run("D"))
    assert m["max_track_error_last_5s"] <= 0.035  # [0.029]


def test_case_E_excessive_constraint_plant_tracks_the_modified_reference():
    m = run_metrics(lienard_run("E"))
    assert m["max_norm_x"] < 5.0
    assert m["max_plant_ref_error_last_5s"] <= 0.025  # [0.020]
    # Finding (Fig. 2.6 not reproduced, see issue note): the reference is dragged into a periodic
    # orbit near the plant's own limit cycle instead of staying close to x_d.
    assert m["max_track_error_last_5s"] > 1.0
    assert m["max_x"][1] > 3.0


def test_case_F_theorem_2_4_1_converges_and_the_unaware_baseline_diverges():
    m = run_metrics(lienard_run("F1"))
    assert m["max_track_error_last_5s"] <= 0.09  # [0.084]
    b = lienard_run("F2")
    norm = np.max(np.abs(b.x), axis=1)
    assert b.t[np.argmax(norm > 2.0)] <= 5.0 and np.any(norm > 2.0)  # [0.95 s]
    assert b.diverged_at is not None and b.diverged_at <= 5.0  # [3.5 s]


# ---------------------------------------------------------------- Example 2.5.2
def test_spacecraft_unsaturated_regulation():
    m = run_metrics(spacecraft_run(False))
    assert m["final_norm_x"] <= 0.05  # 0.045 with the reproduction's Gamma1 = 0.1
    assert m["min_x"][0] >= 0.0
    assert m["max_norm_x"] <= 0.41
    # Fig. 2.8 tick ranges: x2 in [-0.2, 0.4], x3 in [-0.4, 0.2]
    assert -0.2 <= m["min_x"][1] and m["max_x"][1] <= 0.4
    assert -0.4 <= m["min_x"][2] and m["max_x"][2] <= 0.2
    # Fig. 2.10 plots 0.2 x the unsaturated rates within [-1, 2]: rates of order 5, not 30
    assert m["max_abs_du"] <= 10.0  # 4.76


def test_spacecraft_unsaturated_with_the_spec_gains_regulates_faster():
    run = simulate(setups.spacecraft(False, gains=setups.SPACECRAFT_GAINS_SPEC))
    m = run_metrics(run)
    assert m["final_norm_x"] <= 0.01  # [0.007]
    assert m["max_abs_du"] > 20.0  # 32.6: far outside Fig. 2.10's scale


# ---------------------------------------------------------------- Example 2.5.3
def test_scalar_amplitude_only_case_1():
    m = run_metrics(scalar_run(np.inf))
    assert m["rms_track_error_10_50"] <= 0.30  # [0.281]
    assert m["max_track_error_10_50"] <= 1.1  # [1.0]
    assert 0.22 <= m["saturated_fraction"] <= 0.30  # [0.26]
    assert m["max_abs_du"] <= 25.0  # [22.4]


def test_scalar_rate_limit_costs_marginal_degradation_case_2():
    m1 = run_metrics(scalar_run(np.inf))
    m2 = run_metrics(scalar_run(3.0))
    assert m2["rms_track_error_10_50"] <= 1.02 * m1["rms_track_error_10_50"]  # spec: 1.1x
