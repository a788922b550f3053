"""Vehicle kinds: the point mass under Theorem 2.4.1 tracks its own reference; the registry.

Limits are observed on the controller's own command, before any safety clamp: the
``saturation_violations`` counters compare it with the box (to a stated tolerance) and a
deliberately broken limit must make them count.
"""

import dataclasses

import numpy as np
import pytest

from refswarm.agents.control.saturation import rk4_overshoot_bound
from refswarm.agents.vehicle_kinds import (
    VEHICLE_KINDS,
    IdealMover,
    PointMassMover,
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


def _saturated_pointmass(T=3.0, dt=0.01):
    """Start 2 m off a sinusoid with u_max = 3 N, du_max = 10 N/s: both limits are reached."""
    tr = Sinusoid(np.zeros(2), np.array([1.5, 0.0]), np.array([0.0, 8.0]), 20.0, np.pi)
    p0, v0, a0 = tr(0.0)
    opts = dict(true_mass=2.6, true_drag_linear=0.8, true_drag_quadratic=0.15)
    mv = make_mover("pointmass", 2, p0 + 2.0, v0, dict(opts, u_max=3.0, du_max=10.0))
    prev, us = a0, []
    for k in range(int(round(T / dt))):
        p, vv, a = tr((k + 1) * dt)
        mv.step(Setpoint(p, vv, a, (a - prev) / dt), dt)
        prev = a
        us.append(mv.control().copy())
    return mv, np.array(us)


def test_pointmass_own_command_stays_in_the_box_up_to_the_rk4_overshoot_bound():
    mv, us = _saturated_pointmass()
    bound = rk4_overshoot_bound(0.01, 10.0)  # h du_max / 2 = 0.05 N
    assert np.abs(us).max() >= 3.0 - 1e-12  # the amplitude limit is reached...
    assert np.abs(np.diff(us, axis=0)).max() >= 10.0 * 0.01 * (1 - 1e-9)  # ...and the rate one
    assert mv.saturation_violations == 0
    assert 0.5 * bound < mv.clamp_max <= bound  # measured 0.046 N: the bound is nearly attained


def test_a_broken_amplitude_limit_is_counted_on_the_pointmass(monkeypatch):
    """sigma* enforcing 2 u_max instead of u_max: the clamp alone keeps u in the box."""
    pack = PointMassMover._pack

    def broken(self):  # the compiled tick's sigma* bound (fp[10]) doubled, the clamp's kept
        pack(self)
        self._fp[10] = 2.0 * self._fp[2]

    monkeypatch.setattr(PointMassMover, "_pack", broken)
    mv, us = _saturated_pointmass()
    assert np.abs(us).max() <= 3.0  # the clamped output still looks fine...
    assert mv.saturation_violations > 100  # ...but the command is counted (measured 261 of 300)
    assert mv.clamp_max > 1.5 * rk4_overshoot_bound(0.01, 10.0)


def _limited_quadrotor(mode=None, T=5.0, dt=0.01):
    """The sinusoid of the test above with p2_max = 0.095 (hover: 0.074) and 0.3 /s."""
    tr = Sinusoid(np.zeros(2), np.array([1.0, 0.0]), np.array([0.0, 8.0]), 20.0, np.pi)
    p0, v0, a0 = tr(0.0)
    opts = dict(true_mass_factor=1.2, true_inertia_factor=0.8, p2_max=0.095, rate_max=0.3)
    mv = make_mover("quadrotor", 2, p0, v0, opts)
    if mode is not None:  # plain clipping: the adaptation is not told
        veh = mv.vehicle
        veh.config = dataclasses.replace(
            veh.config, limits=dataclasses.replace(veh.config.limits, mode=mode)
        )
    prev = a0
    for k in range(int(round(T / dt))):
        p, vv, a = tr(k * dt)
        mv.step(Setpoint(p, vv, a, (a - prev) / dt if k else np.zeros(2)), dt)
        prev = a
    return mv


def test_quadrotor_own_command_meets_the_p2_box_when_the_limits_act():
    mv = _limited_quadrotor()
    assert mv.limited_steps > 10  # measured 25 controller steps reshaped
    assert mv.saturation_violations == 0  # the commanded p2, not the clamped one
    assert mv.p2_max_seen <= 0.095 * (1 + 1e-9) and mv.p2_max_seen >= 0.095 * (1 - 1e-9)
    assert mv.p2_rate_max <= 0.3 * (1 + 1e-9)


def test_plain_clipping_is_counted_on_the_quadrotor():
    mv = _limited_quadrotor(mode="clip")
    assert mv.limited_steps > 10
    assert mv.saturation_violations == mv.limited_steps  # every clamped step (measured 51)
    assert mv.p2_max_seen > 0.095 * 1.01
