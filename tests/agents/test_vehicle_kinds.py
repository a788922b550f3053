"""Vehicle kinds: the point mass under Theorem 2.4.1 tracks its own reference; the registry."""

import numpy as np
import pytest
from refswarm.agents.vehicle_kinds import (
    VEHICLE_KINDS,
    IdealMover,
    Setpoint,
    make_mover,
    register_kind,
)
from refswarm.dynamics.trajectories import Sinusoid


@pytest.mark.parametrize("dim", [2, 3])
def test_pointmass_tracks_far_from_the_origin_with_wrong_mass_and_drag(dim):
    v = np.zeros(dim)
    v[0] = 1.5
    amp = np.zeros(dim)
    amp[1] = 8.0
    tr = Sinusoid(np.zeros(dim), v, amp, 20.0, np.pi)
    p0, v0, a0 = tr(0.0)
    mv = make_mover(
        "pointmass",
        dim,
        p0 + 0.3,
        v0,
        dict(true_mass=2.6, true_drag_linear=0.8, true_drag_quadratic=0.15, u_max=8.0, du_max=40.0),
    )
    dt, prev, errs = 0.01, a0, []
    for k in range(6000):  # 60 s, 90 m from the origin
        p, vv, a = tr((k + 1) * dt)
        mv.step(Setpoint(p, vv, a, (a - prev) / dt), dt)
        prev = a
        errs.append(np.linalg.norm(mv.position() - p))
    assert np.sqrt(np.mean(np.square(errs[-2000:]))) < 0.05
    assert mv.saturation_violations == 0
    assert mv.reanchors > 10
    assert np.all(np.abs(mv.control()) <= 8.0)


def test_ideal_is_the_setpoint_and_unknown_options_are_refused():
    mv = make_mover("ideal", 2, [0, 0], [1, 0])
    end = Setpoint(np.array([1.0, 2.0]), np.array([0.5, 0.0]), np.zeros(2), np.zeros(2))
    mv.step(end, 0.01, end)
    assert np.array_equal(mv.position(), end.p)
    with pytest.raises(ValueError, match="wheels"):
        make_mover("pointmass", 2, [0, 0], [0, 0], {"wheels": 4})
    with pytest.raises(ValueError, match="unknown vehicle kind"):
        make_mover("submarine", 2, [0, 0], [0, 0])


def test_registry_accepts_a_new_kind():
    @register_kind("test-teleport")
    def _factory(dim, p0, v0, options):
        return IdealMover(dim, p0, v0)

    try:
        assert isinstance(make_mover("test-teleport", 3, [0, 0, 0], [0, 0, 0]), IdealMover)
    finally:
        VEHICLE_KINDS.pop("test-teleport")


def test_quadrotor_tracks_a_sinusoid_at_10_m_with_a_heavier_vehicle_within_p2_limits():
    """Flyable quadrotor (Chapter 3 + position loop) on the Sec. 10.3 sinusoid, +20 % mass."""
    tr = Sinusoid(np.zeros(2), np.array([1.0, 0.0]), np.array([0.0, 8.0]), 20.0, np.pi)
    p0, v0, a0 = tr(0.0)
    mv = make_mover("quadrotor", 2, p0, v0, dict(true_mass_factor=1.2, true_inertia_factor=0.8))
    dt, prev, errs = 0.01, a0, []
    for k in range(1000):  # 10 s
        p, vv, a = tr(k * dt)
        mv.step(Setpoint(p, vv, a, (a - prev) / dt if k else np.zeros(2)), dt)
        prev = a
        errs.append(np.linalg.norm(mv.position() - tr((k + 1) * dt)[0]))
    errs = np.array(errs)
    assert errs.max() < 0.1 and np.sqrt(np.mean(errs**2)) < 0.05  # measured 0.043 / 0.027
    assert abs(mv.altitude_m() - 10.0) < 0.05
    assert mv.saturation_violations == 0
    assert mv.p2_min >= 0.0 and mv.p2_max_seen <= 1.0 and mv.p2_rate_max <= 10.0 * (1 + 1e-9)
    assert mv.control().shape == (2,)
    with pytest.raises(ValueError, match="unknown option"):
        make_mover("quadrotor", 2, p0, v0, dict(thrust=3.0))
