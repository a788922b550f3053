"""The flyable quadrotor: PWM^2 box and rate limits without wind-up, hover, yaw wrapping."""

import math

import numpy as np
import pytest

from refswarm.agents.control.position import PositionLoopGains, attitude_targets
from refswarm.agents.quadrotor_flight import (
    FlyableQuadrotor,
    PwmLimits,
    Setpoint,
    flyable_configuration,
)
from refswarm.dynamics.integrate import SimulationDiverged
from refswarm.dynamics.quadrotor import Quadrotor, QuadrotorParams, hover_state, perturbed

NOMINAL = QuadrotorParams(convention="P")
TRUTH = perturbed(NOMINAL)  # +30 % mass, -20 % inertia


def _manoeuvre(t: float) -> Setpoint:
    """Hover, then a 10 m north + 10 m climb step at t = 1 s, then back east at t = 5 s."""
    if t < 1.0:
        p = [0.0, 0.0, -10.0]
    elif t < 5.0:
        p = [10.0, 0.0, -20.0]
    else:
        p = [0.0, 5.0, -10.0]
    return Setpoint(np.array(p))


def _fly(mode: str, horizon: float = 14.0):
    cfg = flyable_configuration(NOMINAL, limits=PwmLimits(mode=mode))
    veh = FlyableQuadrotor(cfg, Quadrotor(TRUTH), hover_state(NOMINAL, (0.0, 0.0, -10.0)))
    p2, err, limited, t = [veh.p2.copy()], [], 0, []
    try:
        for _ in range(int(round(horizon / cfg.dt))):
            info = veh.step(_manoeuvre(veh.t))
            # the controller's own command, before the clamp that removes round-off
            p2.append((info.p2 if info.p2_commanded is None else info.p2_commanded).copy())
            limited += info.limited
            err.append(np.linalg.norm(veh.x[0:3] - _manoeuvre(veh.t).position))
            t.append(veh.t)
        diverged = None
    except SimulationDiverged as exc:
        diverged = exc
    return cfg, np.array(p2), np.array(err), np.array(t), limited, diverged, veh


def _deviation(veh, sp, n):
    """Max-norm position deviation from the setpoint after each of n steps."""
    out = np.empty(n)
    for i in range(n):
        veh.step(sp)
        out[i] = np.abs(veh.x[0:3] - sp.position).max()
    return out


@pytest.fixture(scope="module")
def reshaped():
    return _fly("reshape")


def test_limits_hold_at_every_step_and_are_active(reshaped):
    cfg, p2, err, t, limited, diverged, veh = reshaped
    assert diverged is None
    lim = cfg.limits
    # observed on the commanded p2 (round-off: 1e-12 of the box, measured 1e-16)
    assert p2.min() >= -1e-12 and p2.max() <= lim.p2_max * (1 + 1e-12)
    rate = np.abs(np.diff(p2, axis=0)).max(axis=1)
    assert rate.max() <= lim.rate_max * cfg.dt * (1 + 1e-12)
    # the manoeuvre drives the command onto its limits
    assert limited > 100
    assert abs(p2.min()) <= 1e-12
    assert rate.max() >= 0.999 * lim.rate_max * cfg.dt


def test_tracking_recovers_after_saturation(reshaped):
    cfg, p2, err, t, limited, diverged, veh = reshaped
    assert err[-1] < 0.05  # observed 0.025 m at t = 14 s (9 s after the last step)
    assert err[-1] < 0.6 * err[np.searchsorted(t, 13.0)]  # and still converging (0.057 at 13 s)
    assert np.degrees(np.abs(veh.x[3:5])).max() < 0.5
    assert err[(t > 4.0) & (t < 5.0)].min() < 1.0  # reached the first target before leaving
    assert np.all(np.isfinite(veh.state))


def test_plain_clipping_fails_where_reshaping_holds(reshaped):
    """The finding of docs/ch03-quadrotor.md §5.4 in the flyable loop: clipping winds up and loses the vehicle."""
    cfg, p2_c, err_c, _t, _lim, diverged, _veh = _fly("clip")
    lost = diverged is not None or err_c[-1] > 1.0
    assert lost
    # and the limit test above fails on it: the command leaves the box, only the clamp holds
    assert p2_c.max() > 1.5 * cfg.limits.p2_max or p2_c.min() < -0.5 * cfg.limits.p2_max
    # the literal exact inverse of docs/ch03-quadrotor.md §3.10 recovers but with a metre-scale excursion
    _cfg, _p2, err_x, t_x, _lim, div_x, _veh = _fly("reshape-exact", horizon=5.0)
    _, _, err_r, t_r, _, _, _ = reshaped
    assert div_x is None
    assert err_x[t_x > 4.8].max() > 2.0 * err_r[(t_r > 4.8) & (t_r <= 5.0)].max()


def test_hover_from_rest_is_held():
    cfg = flyable_configuration(NOMINAL)
    sp = Setpoint(np.array([1.0, 2.0, -10.0]), yaw=0.3)
    x0 = hover_state(NOMINAL, sp.position, yaw=0.3)
    veh = FlyableQuadrotor(cfg, Quadrotor(NOMINAL), x0)
    dev = _deviation(veh, sp, 600)
    assert dev.max() < 1e-9  # an exact equilibrium of the closed loop
    # the 30 % heavier true vehicle sags while the altitude estimate adapts: within 1 cm anyway
    veh = FlyableQuadrotor(cfg, Quadrotor(TRUTH), x0)
    dev = _deviation(veh, sp, 1200)
    t = cfg.dt * np.arange(1, dev.size + 1)
    assert dev.max() < 0.01  # observed 0.0072 m
    assert dev[t >= 2.0].max() < 2e-3  # observed 1.2 mm
    assert dev[t >= 5.0].max() < 3e-4  # observed 0.17 mm


def test_motors_off_start_and_determinism():
    cfg = flyable_configuration(NOMINAL)
    sp = Setpoint(np.array([0.0, 0.0, -10.0]))
    x0 = np.zeros(16)
    x0[2] = -10.0  # at rest, actuators off: the held command starts at p2 = 0
    runs = []
    for _ in range(2):
        veh = FlyableQuadrotor(cfg, Quadrotor(NOMINAL), x0)
        assert np.array_equal(veh.p2, np.zeros(4))
        dev = _deviation(veh, sp, 600)
        runs.append(veh.state.copy())
    assert dev.max() < 0.008  # observed 0.0048 m: the rate limit and the actuator lag
    assert dev[400:].max() < 5e-4  # observed 0.31 mm after 2 s
    assert np.array_equal(runs[0], runs[1])


def test_yaw_setpoint_across_pi_turns_the_short_way():
    cfg = flyable_configuration(NOMINAL)
    x0 = hover_state(NOMINAL, (0.0, 0.0, -10.0), yaw=math.pi - 0.1)
    veh = FlyableQuadrotor(cfg, Quadrotor(NOMINAL), x0)
    sp = Setpoint(np.array([0.0, 0.0, -10.0]), yaw=-math.pi + 0.1)
    psi = []
    for _ in range(600):
        veh.step(sp)
        psi.append(veh.x[5])
    psi = np.array(psi)
    assert psi.min() > math.pi - 0.15  # never swings back through 0
    assert abs(psi[-1] - (math.pi + 0.1)) < 0.01


def test_outer_loop_signs_and_tilt_limit():
    g = PositionLoopGains()
    zero = np.zeros(3)
    # north acceleration -> nose down; east -> right roll
    phi, th, _ = attitude_targets(g, zero, zero, 0.0, zero, zero, np.array([1.0, 0, 0]))
    assert th < 0 and abs(phi) < 1e-12
    assert th == pytest.approx(-math.atan2(1.0, 9.81))
    phi, th, _ = attitude_targets(g, zero, zero, 0.0, zero, zero, np.array([0, 1.0, 0]))
    assert phi > 0 and abs(th) < 1e-12
    # yaw 90 deg: north acceleration is a left roll
    phi, th, _ = attitude_targets(g, zero, zero, math.pi / 2, zero, zero, np.array([1.0, 0, 0]))
    assert phi < 0 and abs(th) < 1e-12
    # far away: the tilt saturates at tilt_max
    far = np.array([1e3, -1e3, 0.0])
    _, _, tilt = attitude_targets(g, zero, zero, 0.3, far, zero, zero)
    assert tilt == pytest.approx(g.tilt_max)


def test_bad_configuration_is_rejected():
    with pytest.raises(ValueError, match="mode"):
        PwmLimits(mode="wind-up")
    with pytest.raises(ValueError, match="positive"):
        PwmLimits(p2_max=0.0)
    with pytest.raises(ValueError, match="convention P"):
        flyable_configuration(QuadrotorParams(convention="L"))
    with pytest.raises(ValueError, match="tilt_max"):
        PositionLoopGains(tilt_max=2.0)
    with pytest.raises(ValueError, match="16 finite"):
        FlyableQuadrotor(flyable_configuration(), Quadrotor(NOMINAL), np.zeros(12))


def test_derivative_is_the_rate_step_uses_and_setpoints_are_checked():
    """The numpy step (the oracle) uses exactly ``derivative``; the compiled step (the
    default) gives the same to 1e-12 (``tests/agents/test_quadrotor_tick.py`` in full)."""
    cfg = flyable_configuration(NOMINAL)
    x0 = hover_state(NOMINAL, (0.0, 0.0, -10.0))
    veh = FlyableQuadrotor(cfg, Quadrotor(TRUTH), x0, compiled=False)
    fast = FlyableQuadrotor(cfg, Quadrotor(TRUTH), x0)
    sp = Setpoint(np.array([1.0, -1.0, -11.0]), yaw=0.2)
    for _ in range(50):
        veh.step(sp)
    z = veh.state.copy()
    d = veh.derivative(z, sp)
    _dxc, p2, _info = veh.command(z, sp)
    assert np.array_equal(d[:16], veh.plant.derivative(0.0, z[:16], p2))
    assert np.array_equal(d[veh.i_p2], np.zeros(4))
    veh.step(sp)
    assert np.allclose(
        veh.state[veh.i_ctrl], z[veh.i_ctrl] + cfg.dt * d[veh.i_ctrl], rtol=0, atol=0
    )
    assert np.array_equal(veh.p2, p2)
    fast.state = z.copy()
    fast.step(sp)
    xc, xc_fast = veh.state[veh.i_ctrl], fast.state[veh.i_ctrl]
    assert np.max(np.abs(xc_fast - xc)) <= 1e-12 * np.max(np.abs(xc))
    assert np.max(np.abs(fast.p2 - p2)) <= 1e-12 * np.max(np.abs(p2))
    with pytest.raises(ValueError, match="position"):
        Setpoint(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="velocity"):
        Setpoint(np.zeros(3), velocity=np.zeros(2))
    with pytest.raises(ValueError, match="yaw"):
        Setpoint(np.zeros(3), yaw=float("inf"))
