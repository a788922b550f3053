"""AIVSDE (7.29)-(7.31): the output is the derivative; tilde vs literal form (A-9, A-10, A-13)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from refswarm.agents.control.observers.aivsde import Aivsde, AivsdeGains
from refswarm.dynamics.integrate import simulate

G = AivsdeGains(k1=10.0, k2=20.0, kb=10.0, alpha_r=0.0, mu=1.0, kr0=145.0)


def _run(g: AivsdeGains, offset: float, T: float = 1.0):
    est = Aivsde(g, 1)

    def r(t):
        return np.array([offset + np.sin(3 * t)])

    def rhs(t, s):
        return est.evaluate(s, r(t))[0]

    tr = simulate(rhs, est.initial_state(r(0.0)), T, 2e-4, every=5)
    err = tr.x[:, 3] - 3 * np.cos(3 * tr.t)  # z - dr/dt
    return tr, np.max(np.abs(err[tr.t >= 0.5]))


def test_output_is_the_derivative_and_shift_invariant_in_tilde_form():
    _, e0 = _run(G, 0.0)
    _, e50 = _run(G, 50.0)
    # inside the boundary layer kb' = kb + kr/mu = 155: error ~ rddot/(kb' k2) + tau_f rddot
    assert e0 < 0.05
    assert e50 == pytest.approx(e0, abs=1e-6)


def test_literal_form_is_not_shift_invariant():
    # With a constant offset the literal -(k1/k2) gamma term is absorbed by the integral in
    # sigma, so the effect is only a slower-decaying transient here (measured: 0.021 vs 0.024);
    # the spec's larger bias (Ex. 7.4.2) comes from a time-varying r containing int(omega).
    lit = replace(G, form="literal")
    _, e0 = _run(lit, 0.0)
    _, e50 = _run(lit, 50.0)
    assert e0 < 0.05
    assert e50 - e0 > 1e-3


def test_switch_off_is_a_dirty_derivative_with_bandwidth_kb_k2():
    _, e = _run(replace(G, switch="off"), 0.0)
    # steady-state error ~ rddot / (kb k2) = 9 / 200 plus the Z-filter lag
    assert 0.02 < e < 0.12


def test_adaptation_ode_and_static_dead_zone():
    g = replace(G, alpha_r=2.0, mu=1e-3, kr0=0.5, switch="sat")
    tr, _ = _run(g, 0.0, T=0.5)
    assert tr.x[-1, 2] > 0.5  # k_r grew while |sigma| >= mu (7.31)
    st = replace(g, adaptation="static")
    tr2, _ = _run(st, 0.0, T=0.5)
    assert tr2.x[-1, 2] == pytest.approx(0.5)  # the state is unused in the static reading


def test_bad_gains_are_rejected():
    with pytest.raises(ValueError):
        AivsdeGains(k1=1, k2=0, kb=1, alpha_r=0, mu=1, kr0=1)
    with pytest.raises(ValueError):
        AivsdeGains(k1=1, k2=1, kb=1, alpha_r=0, mu=1, kr0=1, switch="tanh")
