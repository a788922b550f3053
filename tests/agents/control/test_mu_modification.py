"""The µ-modification baseline of Example 2.5.3 (agents/control/mu_modification.py).

Numbers are measured with the module's guessed parameters (mu = 10, delta = 5 % u_max,
gains 15.5, q giving p = 0.1024); see its docstring.  Reference: the proposed law's RMS error
over [10, 50] s is 0.281 (docs/ch02-saturation.md §6.5, §10).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from refswarm.agents.control.mu_modification import (
    MuModController,
    MuModInitial,
    RateLimitedActuator,
    example_design,
    ideal_parameters,
    mu_modified_command,
)
from refswarm.dynamics.scalar_plant import ScalarPlant
from refswarm.missions.reproduce.ch2_mu import U_MAX, run_mu_modification


@pytest.fixture(scope="module")
def run_free():
    return run_mu_modification(math.inf)


@pytest.fixture(scope="module")
def run_rate():
    return run_mu_modification(3.0)


def lyapunov(run, design) -> np.ndarray:
    """(M7) along a run, with the true parameters of plant (2.79)."""
    th = ScalarPlant().theta
    ip = ideal_parameters(th, design)
    E = run.estimates
    e = run.x - run.x_ref
    dth = E[:, 2:6] - np.array(ip["theta"])
    return (
        design.p * e**2
        + th[5]
        * (
            (E[:, 0] - ip["kx"]) ** 2 / design.gamma_x
            + (E[:, 1] - ip["kr"]) ** 2 / design.gamma_r
            + np.sum(dth**2, axis=1) / design.gamma_theta
        )
        + (E[:, 6] - ip["ku"]) ** 2 / design.gamma_u
    )


# ------------------------------------------------------------------ algebra
def test_mu_command_inside_equals_v_and_limits():
    u_max, mu, delta = 0.94, 10.0, 0.047
    for v in (-0.8, 0.0, 0.5, u_max - delta):
        assert mu_modified_command(v, u_max, mu, delta) == v
    # outside the reduced limit: between u_max - delta and v, inside u_max up to u_max + mu delta
    for v in (1.0, 1.3, u_max + mu * delta):
        uc = mu_modified_command(v, u_max, mu, delta)
        assert u_max - delta < uc <= u_max + 1e-15
        assert mu_modified_command(-v, u_max, mu, delta) == -uc
    assert mu_modified_command(2.0, u_max, mu, delta) > u_max  # beyond u_max + mu delta
    assert mu_modified_command(5.0, u_max, 0.0, delta) == 5.0  # mu = 0: no modification
    assert abs(mu_modified_command(5.0, u_max, 1e9, delta) - (u_max - delta)) < 1e-8
    assert mu_modified_command(7.0, math.inf, mu, delta) == 7.0


def test_ideal_parameters_match_the_plant():
    """kx*, kr*, theta*, ku* of (M7) make (M1) equal the reference model (matching)."""
    d = example_design()
    th = ScalarPlant().theta
    ip = ideal_parameters(th, d)
    plant = ScalarPlant()
    rng = np.random.default_rng(0)
    for x, r in rng.uniform(-2, 2, size=(20, 2)):
        v = ip["kx"] * x + ip["kr"] * r + np.dot(ip["theta"], d.regressor(x))
        lhs = plant.derivative(0.0, np.array([x]), np.array([v]))[0]
        assert abs(lhs - (d.a_ref * x + d.b_ref * r)) < 1e-12
    assert ip["kx"] == pytest.approx(-3.1) and ip["kr"] == pytest.approx(3.0)
    assert ip["ku"] == pytest.approx(1.0 / 3.0)


def test_bad_design_and_initial_raise_clearly():
    with pytest.raises(ValueError, match="a_ref"):
        example_design(a_ref=1.0)
    with pytest.raises(ValueError, match="gamma_u"):
        example_design(gamma_u=0.0)
    with pytest.raises(ValueError, match="s = 4"):
        MuModController(example_design(), MuModInitial(theta=(0.0, 0.0)))
    with pytest.raises(ValueError, match="du_max"):
        RateLimitedActuator(0.0)


# ------------------------------------------------------------------ Example 2.5.3, no rate limit
def test_tracks_without_rate_limit(run_free):
    """Measured RMS[10, 50] = 0.288 (proposed law: 0.281); max error 1.0 like Fig. 2.11."""
    assert run_free.diverged is None
    assert run_free.t[-1] == pytest.approx(50.0)
    rms = run_free.rms_error()
    assert 0.26 <= rms <= 0.32
    late = run_free.t >= 10.0
    assert np.max(np.abs(run_free.x - run_free.x_d)[late]) <= 1.2
    # e = x - x_ref -> 0 is what (M7) guarantees; the modified reference absorbs the deficit
    e = np.abs(run_free.x - run_free.x_ref)
    assert np.max(e[run_free.t >= 40.0]) < 0.5 * np.max(e)


def test_amplitude_bound_holds_and_is_reached(run_free):
    assert np.all(np.abs(run_free.u) <= U_MAX + 1e-12)
    saturated = np.mean(np.abs(run_free.u) >= U_MAX - 1e-9)
    assert 0.2 <= saturated <= 0.35  # measured 0.28 (proposed law: 0.26)
    # the command the controller wants really exceeds the limit
    assert np.max(np.abs(run_free.v)) > 1.2 * U_MAX


def test_lyapunov_function_never_increases_without_rate_limit(run_free):
    """(M7): dV/dt = -q e^2 when the plant gets the modelled u; checks the derived laws (M6)."""
    V = lyapunov(run_free, example_design())
    assert np.max(np.diff(V)) <= 1e-9
    assert V[-1] < 0.7 * V[0]


# ------------------------------------------------------------------ Example 2.5.3, du_max = 3
def test_rate_limited_actuator_respects_both_bounds(run_rate):
    assert run_rate.diverged is None
    assert np.all(np.abs(run_rate.u) <= U_MAX + 1e-12)
    assert np.all(np.abs(run_rate.du) <= 3.0 + 1e-9)
    assert np.max(np.abs(run_rate.du)) == pytest.approx(3.0)  # the rate limit is reached


def test_unmodelled_rate_limit_breaks_the_lyapunov_decrease(run_rate):
    """The method does not know the rate limit: V of (M7) rises (measured 8.5e-5 per step)."""
    V = lyapunov(run_rate, example_design())
    assert np.max(np.diff(V)) > 1e-6


def test_rate_limit_degradation_claim_with_guessed_parameters(run_free, run_rate):
    """Spec §6.5 PROPOSAL: µ-mod RMS with du_max = 3 >= 1.5x its RMS without.  NOT found here.

    With mu = 10 and delta = 5 % u_max the µ-modified command is smooth enough that the
    rate-limited actuator costs only ~5 %: measured 0.3015 vs 0.2883 (ratio 1.046).  The
    proposed law's own ratio is 0.280/0.281 (docs/ch02-saturation.md §10), so it still degrades less, but the
    dissertation's "significantly degraded" is not reproduced with these guessed parameters.
    """
    ratio = run_rate.rms_error() / run_free.rms_error()
    assert 1.0 < ratio < 1.2


def test_rate_limit_degradation_appears_without_the_reduced_limit():
    """With delta = 0 the µ term cannot act (u = sat(v) for any mu): ratio 1.66 >= 1.5.

    This pins down that the claim's outcome hinges on the unknown µ-mod parameters of [33].
    """
    d = example_design(delta_fraction=0.0)
    free = run_mu_modification(math.inf, design=d)
    rate = run_mu_modification(3.0, design=d)
    assert np.all(np.abs(rate.du) <= 3.0 + 1e-9)
    ratio = rate.rms_error() / free.rms_error()
    assert ratio >= 1.5
    assert free.rms_error() <= 0.32  # still tracks as well as the default without the limit


def test_measured_deficit_restores_the_lyapunov_decrease():
    """Option (not the source's method): the deficit from the measured actuator position.

    Then the plant input is exactly what (M5) absorbs, so (M7) decreases again even with the
    rate limit; tracking is about the same as without it (measured RMS 0.297).
    """
    run = run_mu_modification(3.0, measured_deficit=True)
    assert np.all(np.abs(run.du) <= 3.0 + 1e-9)
    V = lyapunov(run, example_design())
    assert np.max(np.diff(V)) <= 1e-9
    assert run.rms_error() <= 0.32
