"""The compiled flyable-quadrotor step against its numpy oracle (``compiled=False``): 1e-12
relative per block of the state on a circle and on random states, parameters and limits, and
the controller's own command before the final clamp inside the PWM^2 box as the oracle's is."""

import dataclasses

import numpy as np
import pytest

from refswarm.agents.control.quadrotor import SingularAttitude
from refswarm.agents.quadrotor_flight import (
    FlyableQuadrotor,
    PwmLimits,
    Setpoint,
    flyable_configuration,
)
from refswarm.agents.vehicle_kinds import QuadrotorMover
from refswarm.agents.vehicle_kinds import Setpoint as TeamSetpoint
from refswarm.dynamics.quadrotor import Quadrotor, QuadrotorParams, hover_state, perturbed
from refswarm.missions.reproduce.ch3 import circle_setpoint

NOMINAL = QuadrotorParams(convention="P")
#: plant (position, angles, body velocities, rates, actuators), reference and lag, chi_1,
#: chi_2, Theta_1, Theta_2, held p2
BLOCKS = ((0, 3), (3, 6), (6, 9), (9, 12), (12, 16), (16, 28), (28, 32), (32, 40), (40, 72),
          (72, 120), (120, 124))  # fmt: skip


def block_error(new: np.ndarray, old: np.ndarray, start: np.ndarray, p2_scale: float) -> float:
    """Largest error of a block relative to its size (before or after the step; the held
    command relative to the command's own scale: a clip to 0 leaves round-off of it)."""
    worst = 0.0
    for i, j in BLOCKS:
        scale = max(np.max(np.abs(old[i:j])), np.max(np.abs(start[i:j])))
        if i == 120:
            scale = max(scale, p2_scale)
        if scale > 0.0:
            worst = max(worst, float(np.max(np.abs(new[i:j] - old[i:j]))) / scale)
    return worst


def pair(limits: PwmLimits | None = None, model=NOMINAL, truth=None, x0=None):
    cfg = flyable_configuration(model, limits=limits)
    truth = perturbed(model) if truth is None else truth
    x0 = hover_state(model, circle_setpoint(0.0).position) if x0 is None else x0
    return (
        FlyableQuadrotor(cfg, Quadrotor(truth), x0),
        FlyableQuadrotor(cfg, Quadrotor(truth), x0, compiled=False),
    )


def box(prev: np.ndarray, lim: PwmLimits, dt: float) -> tuple[np.ndarray, np.ndarray]:
    b = lim.rate_max * dt
    return np.maximum(prev - b, 0.0), np.minimum(prev + b, lim.p2_max)


@pytest.mark.parametrize("rate_max", [10.0, 0.6])
def test_compiled_step_follows_the_oracle_on_a_circle(rate_max):
    """300 steps (1.5 s) of the circle; each step from the same state (1e-12 per step), and
    a free run of both (the closed loops agree to 1e-9 m after 1.5 s; the limited run adds
    round-off at every reshaped step and drifts most: about 1e-13 m)."""
    lim = PwmLimits(rate_max=rate_max)
    new, old = pair(lim)
    free_new, free_old = pair(lim)
    limited = 0
    for _ in range(300):
        old.state = new.state.copy()
        sp = circle_setpoint(old.t)
        free_new.step(sp)
        free_old.step(sp)
        start = old.state.copy()
        a, b = new.step(sp), old.step(sp)
        assert a.limited == b.limited
        limited += b.limited
        err = block_error(new.state, old.state, start, float(np.max(np.abs(b.p2_desired))))
        assert err < 1e-12
        for f in ("p2", "p2_desired", "r_s"):
            va, vb = getattr(a, f), getattr(b, f)
            assert np.max(np.abs(va - vb)) <= 1e-12 * np.max(np.abs(vb))
        assert (a.tilt, a.scale, a.fallback) == pytest.approx((b.tilt, b.scale, b.fallback))
        assert new.t == old.t
    assert np.max(np.abs(free_new.x[:3] - free_old.x[:3])) < 1e-9
    if rate_max < 1.0:
        assert limited > 100  # the rate limit binds: the reshaped reference was exercised
    else:
        assert 0 < limited < 100


CASES = [
    ("reshape", True),
    ("reshape-exact", True),
    ("clip", True),
    ("reshape", False),
    ("none", False),
]


@pytest.mark.parametrize(("mode", "tight"), CASES)
def test_compiled_step_matches_the_oracle_on_random_states(mode, tight):
    """From the same random state (an in-flight state perturbed: attitude, rates, velocities,
    every controller state, the held command), random setpoint, vehicle and limits."""
    rng = np.random.default_rng(11 + CASES.index((mode, tight)))
    limited = fallback = 0
    n = 60
    for _ in range(n):
        if tight:
            lim = PwmLimits(rng.uniform(0.08, 0.2), rng.uniform(0.3, 3.0), mode)
        else:
            lim = PwmLimits(5.0, 1e4, mode)
        model = perturbed(NOMINAL, mass=rng.uniform(0.8, 1.2), inertia=rng.uniform(0.8, 1.2))
        truth = perturbed(
            model, rng.uniform(0.7, 1.4), rng.uniform(0.7, 1.3), k=rng.uniform(0.9, 1.1)
        )
        x0 = hover_state(model, rng.normal(size=3), yaw=rng.uniform(-3.0, 3.0))
        new, old = pair(lim, model, truth, x0)
        z = new.state.copy()
        z[3:5] += rng.uniform(-0.3, 0.3, 2)
        z[6:12] += rng.normal(size=6) * 0.3
        z[12:16] *= rng.uniform(0.9, 1.1, 4)
        z[16:120] *= 1.0 + 0.03 * rng.normal(size=104)
        z[120:] = np.clip(z[120:] * rng.uniform(0.8, 1.2, 4), 0.0, lim.p2_max)
        new.state, old.state = z.copy(), z.copy()
        sp = Setpoint(z[:3] + rng.normal(size=3), rng.normal(size=3), rng.normal(size=3),
                      rng.uniform(-3.5, 3.5))  # fmt: skip
        a, b = new.step(sp), old.step(sp)
        assert a.limited == b.limited and a.fallback == b.fallback
        limited += b.limited
        fallback += b.fallback
        assert block_error(new.state, old.state, z, float(np.max(np.abs(b.p2_desired)))) < 1e-12
        assert np.max(np.abs(a.p2_desired - b.p2_desired)) <= 1e-12 * np.max(np.abs(b.p2_desired))
        assert np.max(np.abs(a.r_s - b.r_s)) <= 1e-12 * np.max(np.abs(b.r_s))
        assert a.scale == pytest.approx(b.scale, rel=1e-12, abs=1e-12)
        if b.limited:  # the controller's own command before the clamp, as the oracle's
            scale = np.max(np.abs(b.p2_commanded))
            assert np.max(np.abs(a.p2_commanded - b.p2_commanded)) <= 1e-12 * scale
            if mode == "reshape":  # the reshaped reference makes it admissible
                lo, hi = box(z[120:], lim, new.dt)
                tol = 1e-9 * lim.p2_max
                assert np.all(a.p2_commanded >= lo - tol) and np.all(a.p2_commanded <= hi + tol)
            assert np.all(a.p2 >= box(z[120:], lim, new.dt)[0])  # the clamp, after it
        else:
            assert a.p2_commanded is None
    if tight:
        assert limited > n // 2
        if mode == "reshape":
            assert fallback > 0  # the exact inversion onto the box (2.73) was exercised
    elif mode == "none":
        assert limited == 0


def test_mover_limits_and_counters_equal_the_oracle_mover():
    """The mission mover (compiled, no Setpoint objects) under a binding rate limit: the
    commanded p2 stays in the box (no violation) and every counter equals the oracle's."""
    opts = {"rate_max": 0.8, "p2_max": 0.12}
    p0, v0 = np.zeros(2), np.array([2.0, 0.0])
    new = QuadrotorMover(2, p0, v0, dict(opts))
    old = QuadrotorMover(2, p0, v0, dict(opts))
    old.vehicle = FlyableQuadrotor(old.cfg, old.vehicle.plant, old.vehicle.x.copy(), compiled=False)
    for k in range(60):
        t = 0.01 * k
        sp = TeamSetpoint(np.array([3.0 * np.sin(t), 2.0 * t]), np.array([3.0 * np.cos(t), 2.0]),
                          np.array([-3.0 * np.sin(t), 0.0]), np.array([-3.0 * np.cos(t), 0.0]))  # fmt: skip
        new.step(sp, 0.01, sp)
        old.step(sp, 0.01, sp)
    assert new.limited_steps == old.limited_steps > 20
    assert new.saturation_violations == old.saturation_violations == 0
    assert new.p2_rate_max <= 0.8 * (1 + 1e-9)
    assert new.p2_rate_max == pytest.approx(old.p2_rate_max, rel=1e-12)
    assert new.p2_min == pytest.approx(old.p2_min, rel=1e-12, abs=1e-15)
    assert new.p2_max_seen == pytest.approx(old.p2_max_seen, rel=1e-12)
    assert np.allclose(new.position(), old.position(), rtol=1e-12, atol=1e-12)


def test_singular_attitude_raises_like_the_oracle_and_keeps_the_state():
    new, old = pair()
    z = new.state.copy()
    z[3] = 1.45  # |cos(phi) cos(theta)| = 0.12 < cos_min = 0.2
    new.state, old.state = z.copy(), z.copy()
    sp = circle_setpoint(0.0)
    with pytest.raises(SingularAttitude):
        old.step(sp)
    with pytest.raises(SingularAttitude, match="0.12"):
        new.step(sp)
    assert np.array_equal(new.state, z) and new.t == 0.0


def test_a_replaced_configuration_reaches_the_compiled_step():
    """The MAVLink bridge replaces ``config`` when a gain parameter changes (apply_gains)."""
    new, old = pair()
    same = pair()[0]
    sp = circle_setpoint(0.0)
    for veh in (new, old):
        veh.config = dataclasses.replace(
            veh.config, position=dataclasses.replace(veh.config.position, kp=4.0, kv=1.0)
        )
    for _ in range(20):
        new.step(sp), old.step(sp), same.step(sp)
    assert block_error(new.state, old.state, old.state, 0.1) < 1e-12
    assert np.max(np.abs(new.x[3:5] - same.x[3:5])) > 1e-4  # the new gains were flown


def test_the_fused_mover_tick_gives_the_bits_of_single_compiled_steps():
    """One kernel call per 10 ms tick (setpoint advanced inside) against the per-step loop
    (forced by an identity ``retarget``, which flies each step through ``step``): 3-D team."""
    opts = {"rate_max": 0.8, "p2_max": 0.12}
    p0, v0 = np.array([0.0, 0.0, 5.0]), np.array([1.0, 0.5, 0.2])
    fused = QuadrotorMover(3, p0, v0, dict(opts))
    loop = QuadrotorMover(3, p0, v0, dict(opts))
    loop.retarget = lambda fsp: fsp
    for k in range(40):
        t = 0.01 * k
        sp = TeamSetpoint(np.array([np.sin(t), 2.0 * t, 5.0 + t]), np.array([np.cos(t), 2.0, 1.0]),
                          np.array([-np.sin(t), 0.0, 0.3]), np.array([-np.cos(t), 0.0, 0.0]))  # fmt: skip
        fused.step(sp, 0.01, sp)
        loop.step(sp, 0.01, sp)
    assert np.array_equal(fused.vehicle.state, loop.vehicle.state)
    assert fused.vehicle.t == loop.vehicle.t
    counters = ("limited_steps", "saturation_violations", "p2_min", "p2_max_seen", "p2_rate_max")
    assert [getattr(fused, c) for c in counters] == [getattr(loop, c) for c in counters]
    assert fused.limited_steps > 10


def test_a_failing_fused_tick_raises_like_the_oracle_and_keeps_the_state():
    new = QuadrotorMover(2, np.zeros(2), np.zeros(2), {})
    old = QuadrotorMover(2, np.zeros(2), np.zeros(2), {})
    old.vehicle = FlyableQuadrotor(old.cfg, old.vehicle.plant, old.vehicle.x.copy(), compiled=False)
    for mv in (new, old):
        mv.vehicle.state[3] = 1.45  # |cos(phi) cos(theta)| = 0.12 < cos_min = 0.2
    z = new.vehicle.state.copy()
    sp = TeamSetpoint(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))
    for mv in (new, old):
        with pytest.raises(SingularAttitude):
            mv.step(sp, 0.01, sp)
    assert np.array_equal(new.vehicle.state, z) and new.vehicle.t == 0.0
    assert (new.limited_steps, new.p2_rate_max) == (old.limited_steps, old.p2_rate_max) == (0, 0.0)
