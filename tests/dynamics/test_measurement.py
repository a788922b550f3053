"""Section 7.5 measurement chain: quantiser, smoothing filter, sampler (spec 2.7, D-8)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from refswarm.dynamics.integrate import simulate
from refswarm.dynamics.measurement import ENCODER_STEP, Sampler, SmoothingFilter, quantise


def test_quantiser_step_and_error():
    assert ENCODER_STEP == pytest.approx(math.pi / 2048)
    y = np.linspace(-1.0, 1.0, 10001)
    q = quantise(y)
    assert np.max(np.abs(q - y)) <= ENCODER_STEP / 2 + 1e-15
    assert np.allclose(np.round(q / ENCODER_STEP), q / ENCODER_STEP)
    assert np.unique(q).size == pytest.approx(2.0 / ENCODER_STEP, abs=2)
    with pytest.raises(ValueError):
        quantise(y, 0.0)


def test_smoothing_filter_step_response():
    f = SmoothingFilter(1)
    tr = simulate(lambda t, s: f.derivative(s, np.array([1.0])), f.initial_state([0.0]), 3, 1e-3)
    y = tr.x[:, 0]
    # zeta = sqrt(2)/2: overshoot exp(-pi zeta / sqrt(1 - zeta^2)) = 4.32 %, unit DC gain
    assert y.max() - 1.0 == pytest.approx(math.exp(-math.pi), rel=1e-3)
    assert y[-1] == pytest.approx(1.0, abs=1e-6)
    # a 1 Hz... 10 rad/s sine is attenuated by 1/sqrt(2) (Butterworth at wn)
    tr = simulate(
        lambda t, s: f.derivative(s, np.array([math.sin(10 * t)])), f.initial_state([0.0]), 6, 1e-3
    )
    assert np.abs(tr.x[tr.t > 3, 0]).max() == pytest.approx(1 / math.sqrt(2), rel=2e-3)


def test_sampler_zero_order_hold_and_seeded_noise():
    a, b = Sampler(0.01, 0.1, seed=3), Sampler(0.01, 0.1, seed=3)
    ts = np.arange(0.0, 0.05, 0.001)
    ya = np.array([a(t, np.array([t])) for t in ts])
    yb = np.array([b(t, np.array([t])) for t in ts])
    assert np.array_equal(ya, yb)
    assert np.unique(ya).size == 5  # held for 10 ms
    quiet = Sampler(0.01)
    assert quiet(0.015, np.array([2.0]))[0] == 2.0
    assert quiet(0.018, np.array([5.0]))[0] == 2.0
