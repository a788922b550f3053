"""Corollary 2.3.1 (variant V3): derivative estimator (2.64)-(2.66) in place of du_d/dt,
combined with the Theorem 2.4.1 limits (an extension the dissertation does not state)."""

import numpy as np

from refswarm.agents.control.derivative_estimator import DerivativeEstimatorGains, estimator_rates
from refswarm.missions.reproduce import ch2_setups as setups
from refswarm.missions.reproduce.ch2 import run_metrics, simulate


def test_estimator_follows_a_signal_and_its_derivative():
    g = DerivativeEstimatorGains()
    h, nu, k2 = 1e-4, np.zeros(1), np.array([g.k2_0])
    errs, derr = [], []
    for k in range(int(5.0 / h)):
        t = k * h
        dnu, dk2 = estimator_rates(np.array([np.sin(2 * t)]) - nu, k2, g)
        nu, k2 = nu + h * dnu, k2 + h * dk2
        if t > 2.0:
            errs.append(abs(np.sin(2 * t) - nu[0]))
            derr.append(abs(2 * np.cos(2 * t) - dnu[0]))
    assert max(errs) < 0.05  # measured 0.031 (boundary layer eps = 0.01, k2 still adapting)
    assert np.mean(derr) < 0.05  # dnu/dt approximates the derivative (amplitude 2); 0.037


def test_corollary_variant_tracks_under_limits_on_case_D():
    run = simulate(setups.lienard("D", variant="V3"))
    m = run_metrics(run)
    # observed before the post-step clamp: moves of at most h du_max / 2 (RK4 at the bound)
    assert m["saturation_violations"] == 0 and m["max_commanded_rate"] <= 2.0 * (1 + 1e-9)
    assert 0.0 < m["max_clamp_move"] <= m["clamp_tolerance"]  # measured 1.9e-4 of 1e-3
    assert m["max_abs_du"] <= 2.0 + 1e-9 and m["max_abs_u"] >= 0.6 - 1e-9
    assert m["max_track_error_last_5s"] <= 0.025  # measured 0.0177
    assert "Theta2" not in run.setup.controller.slices  # no Theta2, no Jacobian needed
