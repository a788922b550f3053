"""Desired trajectories: analytic derivatives against central differences."""

import numpy as np
import pytest

from refswarm.dynamics.trajectories import (
    Blend,
    Circle,
    Hold,
    LawnMower,
    Line,
    Offset,
    Sinusoid,
    Waypoints,
    log_ramp,
)

TRAJ = {
    "line": Line(np.array([1.0, 2.0]), np.array([1.0, -0.5])),
    "sinusoid": Sinusoid(np.zeros(2), np.array([1.0, 0.0]), np.array([0.0, 8.0]), 20.0, np.pi),
    "circle3d": Circle(np.array([0.0, 0.0, -5.0]), 10.0, 30.0),
    "waypoints": Waypoints(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 5.0]]), 1.0),
    "lawnmower": LawnMower(np.zeros(2), 20.0, 6.0, 1.5, 4),
    "offset": Offset(Line(np.zeros(2), np.array([1.0, 0.0])), np.array([0.0, 3.0])),
    "blend": Blend(
        Sinusoid(np.zeros(2), np.array([1.0, 0.0]), np.array([0.0, 8.0]), 20.0),
        Hold(np.array([8.0, -27.0])),
        4.0,
        8.0,
    ),
}


@pytest.mark.parametrize("name", sorted(TRAJ))
def test_derivatives(name):
    tr = TRAJ[name]
    h = 1e-5
    for t in np.linspace(0.3, 40.0, 57):
        p, v, a = tr(t)
        pp, vp, _ = tr(t + h)
        pm, vm, _ = tr(t - h)
        np.testing.assert_allclose(v, (pp - pm) / (2 * h), atol=2e-4)
        # (the lawn-mower's joints, where a jumps, fall between these sample times)
        np.testing.assert_allclose(a, (vp - vm) / (2 * h), atol=2e-3)


def test_lawnmower_is_c1_and_at_constant_speed():
    tr = TRAJ["lawnmower"]
    speeds = [np.linalg.norm(tr(t)[1]) for t in np.linspace(0.0, tr._end(), 400)]
    assert np.allclose(speeds, 1.5)
    # C^1 at every leg/turn joint: p and v continuous, while a jumps by v^2 / r = 0.75
    cycle, eps = tr._Tleg + tr._Tturn, 1e-9
    joints = [i * cycle + tr._Tleg for i in range(tr.legs - 1)]
    joints += [(i + 1) * cycle for i in range(tr.legs - 1)]
    for tj in joints:
        (p0, v0, a0), (p1, v1, a1) = tr(tj - eps), tr(tj + eps)
        assert np.linalg.norm(p1 - p0) <= 2 * eps * 1.5 * (1 + 1e-6) + 1e-12
        assert np.linalg.norm(v1 - v0) <= 2 * eps * 0.75 * (1 + 1e-6) + 1e-12
        assert abs(np.linalg.norm(a1 - a0) - 0.75) < 1e-6


def test_log_ramp_ends():
    assert log_ramp(0.0, 1.0, 3.0, 0.5, 2048.0) == 0.5
    assert log_ramp(4.0, 1.0, 3.0, 0.5, 2048.0) == 2048.0
    mid = log_ramp(2.5, 1.0, 3.0, 0.5, 2048.0)
    assert mid == pytest.approx(np.sqrt(0.5 * 2048.0))
