"""Team reference system (10.1)-(10.8): the compiled kernels against the numpy oracle,
symmetry, cut-offs, ramps."""

import numpy as np
import pytest

from refswarm.agents.plan import Action, TaskDef, TeamPlan
from refswarm.agents.replica import Replica
from refswarm.comms.messages import Decision
from refswarm.dynamics.team_reference import (
    ReferenceParameters,
    collision_force,
    obstacle_force,
    pair_potential_zero,
    phi,
)
from refswarm.dynamics.trajectories import Line
from tests.dynamics.team_reference_oracle import collision_force_loop


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("n", [2, 5, 12, 40])
def test_compiled_force_equals_per_pair_loop(n, dim):
    rng = np.random.default_rng(n * 10 + dim)
    pos = rng.uniform(-2.0, 2.0, (n, dim))
    mask = ~np.eye(n, dtype=bool)
    mask[0, 1] = mask[1, 0] = False  # an inactive pair
    beta = rng.uniform(0.3, 3.0, (n, n))
    beta = 0.5 * (beta + beta.T)
    for b in (0.5, beta):
        f = collision_force(pos, -0.5, b, 6.0, mask)
        g = collision_force_loop(pos, -0.5, b, 6.0, mask)
        np.testing.assert_allclose(f, g, rtol=1e-12, atol=1e-12)


def test_forces_are_antisymmetric_so_they_sum_to_zero():
    rng = np.random.default_rng(0)
    pos = rng.uniform(-1.5, 1.5, (8, 2))
    f = collision_force(pos, -0.5, 0.5, 6.0, ~np.eye(8, dtype=bool))
    assert np.max(np.abs(f)) > 1e-3
    assert np.max(np.abs(f.sum(axis=0))) < 1e-12 * max(1.0, np.max(np.abs(f)))


def test_direction_and_zero_force_distance():
    # alpha < 0: repulsive below d0 = (beta/|alpha|)^(1/6) = 1 m, attractive beyond
    assert pair_potential_zero(-0.5, 0.5) == pytest.approx(1.0)
    mask = ~np.eye(2, dtype=bool)
    for d, sign in ((0.8, +1), (1.3, -1)):
        pos = np.array([[0.0, 0.0], [d, 0.0]])
        f = collision_force(pos, -0.5, 0.5, 6.0, mask)
        assert np.sign(f[1, 0]) == sign  # vehicle 2 pushed along +x when repulsive
        assert f[0, 0] == pytest.approx(-f[1, 0])
    # printed magnitudes of the spec (§2.4): phi(0.8)=5.4, phi(0.6)=219 m/s^2
    assert phi(0.8, -0.5, 0.5) == pytest.approx(5.4, abs=0.05)
    assert phi(0.6, -0.5, 0.5) == pytest.approx(219, rel=0.01)


def test_force_shift_makes_the_force_continuous_at_the_cut_offs():
    mask = ~np.eye(2, dtype=bool)
    for d in (6.0 - 1e-9, 6.0 + 1e-9):
        pos = np.array([[0.0, 0.0], [d, 0.0]])
        assert np.max(np.abs(collision_force(pos, -0.5, 0.5, 6.0, mask))) < 1e-12
    obst = np.array([[0.0, 0.0]])
    near = obstacle_force(np.array([[4.0 - 1e-9, 0.0]]), obst, 8.0, 4.0)
    assert abs(near[0, 0]) < 1e-8
    f = obstacle_force(np.array([[1.0, 0.0]]), obst, 8.0, 4.0)
    assert f[0, 0] == pytest.approx(8.0 * (1.0 - 1.0 / 16.0))  # gamma (1/d^2 - 1/R^2), outward


def _plan(beta0=0.5, ramp_s=3.0):
    n = 4
    params = ReferenceParameters(zeta=np.full(n, 0.9), omega0=np.full(n, 0.7))
    path = Line(np.zeros(2), np.array([1.0, 0.0]))
    rng = np.random.default_rng(4)
    X0 = np.zeros((n, 4))
    X0[:, :2] = [[0.4, 0.3], [-0.5, 0.6], [0.2, -0.7], [-0.6, -0.4]]
    X0[:, :2] += rng.uniform(-0.05, 0.05, (n, 2))
    X0[:, 2] = 1.0
    tasks = {
        1: TaskDef(1, "compact", (Action("all", lambda i, p: path),)),
        2: TaskDef(2, "spread", (Action("all", beta=2048.0, ramp_s=ramp_s),)),
    }
    return TeamPlan((1, 2, 3, 4), 0.01, params, beta0, np.zeros((0, 2)), X0, (path,) * n, tasks)


def _max_speed_after_spread(ramp_s):
    rep = Replica(_plan(ramp_s=ramp_s), 100)
    rep.advance_to(1500)
    rep.insert(Decision(1, 1, 2, 1500))
    vmax = 0.0
    for _ in range(1000):
        rep.step()
        vmax = max(vmax, float(np.max(np.linalg.norm(rep.X[:, 2:], axis=1))))
    side = np.linalg.norm(rep.X[:, None, :2] - rep.X[None, :, :2], axis=-1)
    np.fill_diagonal(side, np.inf)
    return vmax, float(side.min())


def test_beta_change_is_ramped_and_a_step_would_launch_the_references():
    v_ramp, side = _max_speed_after_spread(3.0)
    v_step, _ = _max_speed_after_spread(0.0)
    assert (
        v_ramp <= 1.7
    )  # docs/ch10-cooperative.md §3.1: the 3 s log ramp keeps them at <= 1.4-1.6 m/s
    assert v_step > 10.0  # docs/ch10-cooperative.md §3.1: a step launched references at 31 m/s
    assert side == pytest.approx(
        2.0, abs=0.1
    )  # spread-task side 2.00 m (docs/ch10-cooperative.md §2.7)


def test_centroid_follows_the_desired_point():
    rep = Replica(_plan(), 10)
    rep.advance_to(2000)
    centroid = rep.X[:, :2].mean(axis=0)
    assert (
        np.linalg.norm(centroid - np.array([20.0, 0.0])) < 1e-3
    )  # docs/ch10-cooperative.md §2.2 (3e-6 m)


def test_acceleration_limit_is_smooth_bounded_and_nearly_identity_when_small():
    from refswarm.dynamics.team_reference import limit_acceleration

    rng = np.random.default_rng(3)
    acc = rng.normal(0.0, 30.0, (200, 3))
    vel = np.zeros((200, 3))
    out = limit_acceleration(acc, vel, 2.0, None)
    assert np.all(np.linalg.norm(out, axis=1) < 2.0)
    # direction kept (isotropic)
    cos = np.sum(out * acc, axis=1) / (np.linalg.norm(out, axis=1) * np.linalg.norm(acc, axis=1))
    assert np.all(cos > 1 - 1e-12)
    small = np.array([[2.0 / 3.0, 0.0]])
    got = limit_acceleration(small, np.zeros((1, 2)), 2.0, None)
    assert got[0, 0] == pytest.approx((2.0 / 3.0) / (1 + 1 / 81) ** 0.25, rel=1e-14)
    assert 0.996 < got[0, 0] / small[0, 0] < 0.997  # 0.3 % smaller at a third of a_max


def test_speed_governor_stops_the_speed_near_its_limit():
    """A reference pushed at a_max along its velocity settles at about v_max (soft limit)."""
    from refswarm.dynamics.team_reference import limit_acceleration

    v = np.array([[1.0, 0.0]])
    push = np.array([[2.0, 0.0]])
    for _ in range(20000):  # 200 s of Euler at 10 ms, plenty to reach the equilibrium
        v = v + 0.01 * limit_acceleration(push, v, 2.0, 4.0)
    assert 3.6 < v[0, 0] < 4.05
    slow = limit_acceleration(push, np.array([[2.0, 0.0]]), 2.0, 4.0)
    assert slow[0, 0] > 0.9 * limit_acceleration(push, np.zeros((1, 2)), 2.0, None)[0, 0]


def test_limited_reference_replicas_stay_bit_identical():
    n = 5
    params = ReferenceParameters(np.full(n, 0.9), np.full(n, 0.7), accel_max=1.5, speed_max=3.0)
    path = Line(np.zeros(2), np.array([1.0, 0.0]))
    X0 = np.zeros((n, 4))
    X0[:, 0] = np.arange(n) * 1.2 - 2.0
    X0[:, 1] = [0.3, -0.2, 0.5, 0.0, -0.4]
    tasks = {2: TaskDef(2, "spread", (Action("all", beta=2048.0, ramp_s=5.0),))}
    plan = TeamPlan(
        tuple(range(1, n + 1)), 0.01, params, 0.5, np.zeros((0, 2)), X0, (path,) * n, tasks
    )
    a, b = Replica(plan, 500), Replica(plan, 500)
    dec = Decision(1, 1, 2, 100)
    a.insert(dec)
    a.advance_to(400)
    b.advance_to(300)
    assert b.insert(dec) == "replayed"
    b.advance_to(400)
    assert np.array_equal(a.history(0, 400), b.history(0, 400))
    acc = np.diff(a.history(0, 400)[:, :, 2:], axis=0) / 0.01
    assert np.linalg.norm(acc, axis=-1).max() < 1.5


def test_closing_damping_is_antisymmetric_and_acts_only_on_closing_pairs():
    from refswarm.dynamics.team_reference import closing_damping_force

    rng = np.random.default_rng(5)
    pos = rng.uniform(-3.0, 3.0, (7, 2))
    vel = rng.normal(0.0, 2.0, (7, 2))
    mask = ~np.eye(7, dtype=bool)
    f = closing_damping_force(pos, vel, 8.0, 4.0, mask)
    assert np.max(np.abs(f)) > 1e-2
    assert np.max(np.abs(f.sum(axis=0))) < 1e-12 * np.max(np.abs(f))
    two = np.array([[0.0, 0.0], [2.0, 0.0]])
    closing = closing_damping_force(
        two, np.array([[1.0, 0.0], [-1.0, 0.0]]), 8.0, 4.0, mask[:2, :2]
    )
    # s = -2 m/s, w = (1 - 4/16)^2 = 0.5625: 8 * 0.5625 * 2 = 9 m/s^2, pushing 0 toward -x
    np.testing.assert_allclose(closing, [[-9.0, 0.0], [9.0, 0.0]], rtol=1e-12)
    opening = closing_damping_force(
        two, np.array([[-1.0, 0.0], [1.0, 0.0]]), 8.0, 4.0, mask[:2, :2]
    )
    assert np.all(opening == 0.0)


def test_obstacle_damping_acts_only_on_a_reference_heading_for_the_obstacle():
    from refswarm.dynamics.team_reference import obstacle_damping_force

    obst = np.array([[0.0, 0.0]])
    pos = np.array([[2.0, 0.0], [-1.0, 0.0], [0.0, 5.0]])
    # heading in at 2 m/s from 2 m, range 4 m: 8 * (1 - 4/16)^2 * 2 = 9 m/s^2 outward;
    # moving away; out of range
    vel = np.array([[-2.0, 0.0], [-1.0, 0.0], [0.0, -3.0]])
    f = obstacle_damping_force(pos, vel, obst, 8.0, 4.0)
    np.testing.assert_allclose(f, [[9.0, 0.0], [0.0, 0.0], [0.0, 0.0]], rtol=1e-12)
    # sliding past (velocity normal to the radius): untouched
    assert np.all(obstacle_damping_force(pos[:1], np.array([[0.0, 2.0]]), obst, 8.0, 4.0) == 0)
