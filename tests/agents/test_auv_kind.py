"""The ``auv`` vehicle kind: SQUID-2 + the Sec. 6.4 law following a tracked setpoint."""

import math

import numpy as np
import pytest

import refswarm.agents.auv_kind  # noqa: F401  (registers "auv")
from refswarm.agents.auv_kind import TAU_TOL, AuvMover
from refswarm.agents.vehicle_kinds import Setpoint, make_mover


def _wave(t, v=0.5, amp=4.0, period=60.0):
    w = 2 * math.pi / period
    return Setpoint(
        np.array([v * t, amp * math.sin(w * t)]),
        np.array([v, amp * w * math.cos(w * t)]),
        np.array([0.0, -amp * w * w * math.sin(w * t)]),
        np.array([0.0, -amp * w**3 * math.cos(w * t)]),
    )


def _fly(options, t_final=20.0, dt=0.01, offset=(0.0, 0.0)):
    s0 = _wave(0.0)
    m = make_mover("auv", 2, s0.p + np.asarray(offset), s0.v, options)
    errs, taus = [], []
    for k in range(int(round(t_final / dt))):
        m.step(_wave(k * dt), dt, _wave((k + 1) * dt))
        errs.append(np.linalg.norm(m.position() - _wave((k + 1) * dt).p))
        taus.append(m.control().copy())
    return m, np.array(errs), np.array(taus)


def test_auv_tracks_a_gentle_wave_with_unknown_perturbed_parameters():
    m, errs, taus = _fly({"seed": 3, "perturbation": 0.1})
    assert m.true_params != make_mover("auv", 2, [0, 0], [0.5, 0], {"perturbation": 0}).true_params
    assert errs.max() < 0.05 and errs[-1000:].max() < 0.03
    # |tau1| reaches 30 N in the first seconds: the law's own command (re-evaluated at the
    # reshaped reference input) stays in the box to round-off, not merely the clipped output
    assert np.abs(taus[:, 0]).max() == 30.0
    assert m.saturation_violations == 0 and m.tau_excess_max <= TAU_TOL
    # position() is the point a_off ahead of the centre of gravity
    x, y, psi = m.state()[:3]
    assert np.allclose(m.position(), [x + math.cos(psi), y + math.sin(psi)])
    # deterministic
    m2, errs2, _ = _fly({"seed": 3, "perturbation": 0.1})
    assert np.array_equal(errs, errs2) and np.array_equal(m.state(), m2.state())


def test_auv_options_are_checked():
    with pytest.raises(ValueError, match="unknown option"):
        make_mover("auv", 2, [0, 0], [0, 0], {"speed": 1})
    with pytest.raises(ValueError, match="planar"):
        make_mover("auv", 3, [0, 0, 0], [0, 0, 0], {})
    with pytest.raises(ValueError, match="a_s"):
        make_mover("auv", 2, [0, 0], [0, 0], {"a_off": 0.15})


SATURATED = dict(seed=3, tau1_max=5.0, tau2_max=2.0)


def test_auv_own_command_stays_in_the_box_while_saturated():
    """2 m off the wave with 5 N / 2 N m: tau is at a bound most of the time (measured 83 %)."""
    m, _, taus = _fly(SATURATED, t_final=5.0, offset=(0.0, 2.0))
    at_bound = np.any(np.abs(taus) >= np.array([5.0, 2.0]), axis=1)
    assert at_bound.mean() > 0.5
    assert m.saturation_violations == 0
    assert m.tau_excess_max <= TAU_TOL  # measured 1e-13: round-off of the exact inverse


def test_a_clip_without_the_reshaped_reference_is_counted(monkeypatch):
    """Break the limit: clip tau* but leave r_s alone, so the law never produces the clip."""
    pack = AuvMover._pack

    def broken(self):  # the compiled tick clips tau* without recomputing r_s (lp[13] = 0)
        pack(self)
        self._lp[13] = 0.0

    monkeypatch.setattr(AuvMover, "_pack", broken)
    m, _, taus = _fly(SATURATED, t_final=5.0, offset=(0.0, 2.0))
    assert np.abs(taus).max(axis=0).tolist() == [5.0, 2.0]  # the applied tau looks fine...
    assert m.saturation_violations > 100  # ...the law's command does not (measured 478 of 500)
