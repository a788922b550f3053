"""Position-only sensing of the ``pointmass`` kind: the Chapter 7 observer's velocity estimate
drives the Theorem 2.4.1 compensator (issue 8, part 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from refswarm.agents.vehicle_kinds import Setpoint, make_mover


def _circle(t: float) -> Setpoint:
    w, R = 0.2, 5.0
    c, s = math.cos(w * t), math.sin(w * t)
    return Setpoint(
        p=np.array([R * c, R * s]),
        v=np.array([-R * w * s, R * w * c]),
        a=np.array([-R * w * w * c, -R * w * w * s]),
        j=np.array([R * w**3 * s, -R * w**3 * c]),
    )


def _fly(options: dict, T: float = 6.0, dt: float = 0.01):
    sp0 = _circle(0.0)
    mover = make_mover("pointmass", 2, sp0.p, sp0.v, options)
    perr, verr = [], []
    for k in range(int(round(T / dt))):
        t = k * dt
        mover.step(_circle(t), dt, _circle(t + dt))
        ref = _circle(t + dt)
        perr.append(np.linalg.norm(mover.position() - ref.p))
        verr.append(np.linalg.norm(mover.velocity_estimate() - mover.velocity()))
    return np.array(perr), np.array(verr), mover


def test_position_only_tracks_like_full_state():
    common = {"true_mass": 2.4, "true_drag_linear": 0.4}
    p_full, v_full, _ = _fly(common)
    p_po, v_po, mover = _fly({**common, "position_only": 1})
    assert np.all(v_full == 0.0)
    n2 = int(2.0 / 0.01)
    # 5 mm noise sampled at 100 Hz dominates the velocity error (measured rms 0.13, max 0.24)
    assert np.sqrt(np.mean(v_po[n2:] ** 2)) < 0.2
    assert v_po[n2:].max() < 0.4
    # tracking: measured max 0.05 m against 0.004 m with full-state feedback
    assert p_po[n2:].max() < 0.1
    assert p_full[n2:].max() < 0.01
    assert mover.saturation_violations == 0


def test_unknown_sensing_option_rejected():
    with pytest.raises(ValueError, match="unknown option"):
        make_mover("pointmass", 2, np.zeros(2), np.zeros(2), {"position_onli": 1})
