"""The compiled team-reference kernel (one fused RK4 step of (10.5)-(10.8)) against the numpy
oracle it replaced, to 1e-12 relative, on random teams: 2-D and 3-D, inactive vehicles,
obstacles in range, per-pair beta, acceleration/speed limits and closing damping on and off."""

import numpy as np
import pytest

from refswarm.agents.plan import TeamPlan
from refswarm.agents.replica import Replica
from refswarm.dynamics.team_reference import (
    ReferenceParameters,
    closing_damping_force,
    limit_acceleration,
    obstacle_damping_force,
    obstacle_force,
    team_acceleration,
)
from refswarm.dynamics.trajectories import Blend, Line, Sinusoid
from tests.dynamics import team_reference_oracle as oracle

REL = 1e-12


def close(got: np.ndarray, want: np.ndarray, rel: float = REL) -> float:
    """Largest error relative to the largest entry of the oracle's array."""
    assert got.shape == want.shape
    scale = max(float(np.max(np.abs(want))), 1e-300)
    err = float(np.max(np.abs(got - want))) / scale
    assert err <= rel, err
    return err


def random_team(rng, n: int, dim: int, limits: bool, damping: bool, n_obst: int):
    params = ReferenceParameters(
        zeta=rng.uniform(0.5, 1.2, n),
        omega0=rng.uniform(0.3, 1.5, n),
        dim=dim,
        accel_max=2.0 if limits else None,
        speed_max=4.0 if limits else None,
        closing_damping=8.0 if damping else 0.0,
        r_damping=4.0,
        obstacle_damping=4.0 if damping else 0.0,
        r_obstacle_damping=3.0,
    )
    spread = 0.9 * n ** (1.0 / dim)
    X = np.zeros((n, 2 * dim))
    X[:, :dim] = rng.uniform(-spread, spread, (n, dim))
    X[:, dim:] = rng.normal(0.0, 2.0, (n, dim))
    obst = rng.uniform(-spread, spread, (n_obst, dim))
    return params, X, obst


CASES = [
    (n, dim, limits, damping, n_obst)
    for n, dim in ((2, 2), (5, 3), (16, 2), (30, 3), (64, 2))
    for limits, damping, n_obst in ((False, False, 0), (True, True, 3), (False, True, 5))
]


@pytest.mark.parametrize(("n", "dim", "limits", "damping", "n_obst"), CASES)
def test_compiled_acceleration_equals_the_numpy_oracle(n, dim, limits, damping, n_obst):
    rng = np.random.default_rng(1000 * n + 10 * dim + n_obst)
    params, X, obst = random_team(rng, n, dim, limits, damping, n_obst)
    active = rng.uniform(size=n) > 0.2
    mask = active[:, None] & active[None, :] & ~np.eye(n, dtype=bool)
    des = tuple(rng.normal(0.0, 1.0, (n, dim)) for _ in range(3))
    bmat = rng.uniform(0.3, 3.0, (n, n))
    bmat = 0.5 * (bmat + bmat.T)
    for beta in (0.5, bmat):
        got = team_acceleration(X, des, params, beta, mask, obst)
        want = oracle.team_acceleration(X, des, params, beta, mask, obst)
        close(got, want)
    pos, vel = X[:, :dim], X[:, dim:]
    close(
        closing_damping_force(pos, vel, 8.0, 4.0, mask),
        oracle.closing_damping_force(pos, vel, 8.0, 4.0, mask),
    )
    acc = rng.normal(0.0, 5.0, (n, dim))
    close(limit_acceleration(acc, vel, 2.0, 4.0), oracle.limit_acceleration(acc, vel, 2.0, 4.0))
    if n_obst:
        fo = oracle.obstacle_force(pos, obst, 8.0, 4.0)
        got = obstacle_force(pos, obst, 8.0, 4.0)
        if fo is None:  # none in range: exactly zero
            assert np.all(got == 0.0)
        else:
            close(got, fo)
        close(
            obstacle_damping_force(pos, vel, obst, 4.0, 3.0),
            oracle.obstacle_damping_force(pos, vel, obst, 4.0, 3.0),
        )


def _plan(rng, n, dim, limits, damping, n_obst) -> TeamPlan:
    params, X, obst = random_team(rng, n, dim, limits, damping, n_obst)
    v = np.zeros(dim)
    v[0] = 1.0
    amp = np.zeros(dim)
    amp[1] = 3.0
    line = Line(np.zeros(dim), v)
    sine = Sinusoid(np.zeros(dim), v, amp, 12.0)
    # two trajectory groups and a blend, so the per-group fill of the stage inputs is used
    trajs = tuple(line if i % 2 else Blend(line, sine, 0.02, 0.1) for i in range(n))
    return TeamPlan(tuple(range(1, n + 1)), 0.01, params, 0.5, obst, X, trajs, {})


@pytest.mark.parametrize(("n", "dim", "limits", "damping", "n_obst"), CASES)
def test_replica_steps_equal_the_numpy_oracle_steps(n, dim, limits, damping, n_obst):
    """Ten replica steps (fused kernel) vs ten oracle RK4 steps, each from the same state."""
    rng = np.random.default_rng(7 * n + dim)
    plan = _plan(rng, n, dim, limits, damping, n_obst)
    rep = Replica(plan, 20)
    state = rep.state
    if n > 4:  # one lost vehicle: a masked row and column
        state.active[n // 2] = False
        state._refresh()
    for k in range(10):
        X = rep.X.copy()
        rep.step()
        want_X, want_acc = oracle.rk4_step(X, k, state, plan)
        close(rep.X, want_X)
        close(rep.acc, want_acc)


def test_replica_trajectory_follows_the_oracle_over_a_mission_second():
    """100 steps of a 24-vehicle 3-D team: the two integrations stay within 1e-10."""
    rng = np.random.default_rng(3)
    plan = _plan(rng, 24, 3, True, True, 4)
    rep = Replica(plan, 200)
    rep.advance_to(100)
    X = plan.X0.copy()
    M = plan.initial_state()
    for k in range(100):
        X, _ = oracle.rk4_step(X, k, M, plan)
    close(rep.X, X, 1e-10)


def test_the_replica_runs_the_compiled_kernel():
    """The replica step goes through the numba kernel (no interpreted fallback)."""
    from refswarm.dynamics.team_reference import team_steps

    rng = np.random.default_rng(0)
    rep = Replica(_plan(rng, 4, 2, False, False, 0), 5)
    rep.step()
    assert len(team_steps.signatures) >= 1
    assert team_steps.nopython_signatures
