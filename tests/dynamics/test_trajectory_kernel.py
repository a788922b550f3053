"""The compiled desired trajectories (flat programs) against the Python classes, to 1e-12: every
trajectory type, 2-D and 3-D, shared nodes, nested blends and offsets, Python-only subclasses,
and the beta log-ramp; the replica's multi-step calls against its single steps, bit for bit."""

import math

import numpy as np
import pytest

from refswarm.agents.plan import Action, TaskDef, TeamPlan
from refswarm.agents.replica import Replica
from refswarm.comms.messages import Decision
from refswarm.dynamics.team_reference import ReferenceParameters
from refswarm.dynamics.trajectories import (
    Blend,
    Circle,
    Hold,
    LawnMower,
    Line,
    Offset,
    Sinusoid,
    Trajectory,
    Waypoints,
    log_ramp,
)
from refswarm.dynamics.trajectory_kernel import EXTERNAL, encode, evaluate, log_ramp_k

REL = 1e-12


def _v(dim, *xs):
    a = np.zeros(dim)
    a[:] = xs[:dim] + (0.0,) * (dim - min(dim, len(xs)))
    return a


def leaves(dim: int) -> dict[str, Trajectory]:
    return {
        "hold": Hold(_v(dim, 3.0, -2.0, 1.0)),
        "line": Line(_v(dim, 1.0, 2.0, -1.0), _v(dim, 1.0, -0.5, 0.25), 0.7),
        "sinusoid": Sinusoid(_v(dim, 0.0, 1.0), _v(dim, 1.0), _v(dim, 0.0, 8.0, 1.0), 20.0, 0.3),
        "circle": Circle(_v(dim, 0.0, 0.0, -5.0), 10.0, 30.0, 1.1),
        "waypoints": Waypoints(
            np.array([_v(dim, 0.0, 0.0), _v(dim, 10.0, 0.0, 2.0), _v(dim, 10.0, 5.0)]), 1.0, 0.5
        ),
        "lawnmower": LawnMower(_v(dim, 1.0, -1.0, -3.0), 20.0, 6.0, 1.5, 4, -1.0, 0.2),
    }


class Spiral(Trajectory):
    """A user's own trajectory type (no encoder): evaluated in Python, handed to the kernel."""

    dim = 2

    def __call__(self, t):
        return (
            np.array([math.cos(t), math.sin(t)]) * t,
            np.array([math.cos(t) - t * math.sin(t), math.sin(t) + t * math.cos(t)]),
            np.zeros(2),
        )


def _team(dim: int) -> list[Trajectory]:
    lv = leaves(dim)
    sine, hold, mower = lv["sinusoid"], lv["hold"], lv["lawnmower"]
    blend = Blend(sine, Offset(hold, _v(dim, 0.0, 3.0)), 4.0, 8.0)
    nested = Blend(blend, Offset(mower, _v(dim, -1.0, 2.0, 0.5)), 9.0, 5.0)
    instant = Blend(lv["line"], lv["circle"], 2.0, 0.0)
    team = list(lv.values()) + [blend, nested, instant, sine, blend]  # shared objects too
    if dim == 2:
        team.append(Blend(Spiral(), hold, 3.0, 4.0))
    return team


def _close(got, want):
    scale = max(float(np.max(np.abs(want))), 1.0)
    err = float(np.max(np.abs(got - want))) / scale
    assert err <= REL, err


@pytest.mark.parametrize("dim", [2, 3])
def test_every_trajectory_type_compiled_equals_python(dim):
    team = _team(dim)
    prog = encode(team, dim)
    assert prog.nodes.shape[0] < len(team) + 8  # shared objects are one node each
    assert (EXTERNAL in prog.nodes[:, 0]) == (dim == 2)
    # times across every leg, turn, blend window and both ends (and exactly on some joints)
    times = np.concatenate([np.linspace(-1.0, 160.0, 1601), [0.5, 4.0, 12.0, 9.0, 14.0, 0.2]])
    for t in times:
        got = evaluate(prog, float(t))
        for i, tr in enumerate(team):
            p, v, a = tr(float(t))
            _close(got[:, i], np.stack([p, v, a]))


def test_compiled_log_ramp_equals_python():
    for args in ((5.0, 4.0, 0.5, 2.0), (5.0, 4.0, 0.0, 2.0), (5.0, 0.0, 1.0, 3.0)):
        for t in np.linspace(0.0, 12.0, 241):
            want = log_ramp(float(t), *args)
            assert abs(log_ramp_k(float(t), *args) - want) <= REL * max(abs(want), 1.0)


def _plan(dim: int, trajs) -> TeamPlan:
    n = len(trajs)
    rng = np.random.default_rng(dim)
    X0 = np.zeros((n, 2 * dim))
    X0[:, :dim] = rng.uniform(-6.0, 6.0, (n, dim))
    params = ReferenceParameters(np.full(n, 0.9), np.full(n, 0.7), dim=dim, accel_max=3.0)
    tasks = {
        1: TaskDef(1, "spread", (Action("all", beta=2.0, ramp_s=1.0),)),
        2: TaskDef(2, "circle", (Action("all", lambda i, p: leaves(dim)["circle"], blend_s=0.5),)),
        3: TaskDef(3, "investigate", (Action("payload", pair_beta_scale=3.0, ramp_s=0.5),)),
        4: TaskDef(4, "pack", (Action("payload", pair_beta_scale=0.5),)),
    }
    return TeamPlan(
        tuple(range(1, n + 1)), 0.01, params, 0.5, np.zeros((0, dim)), X0, tuple(trajs), tasks
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_replica_batches_are_bit_identical_to_single_steps(dim):
    """``advance_to`` integrates between decision stamps in one compiled call; the states are
    those of one call per step, to the bit, through a beta ramp, pair-scale ramps and a task
    switch."""
    plan = _plan(dim, _team(dim)[:9])
    decs = [
        Decision(1, 1, 1, 40, 0, None, ()),
        Decision(3, 1, 3, 60, 0, None, (1, 2, 3)),
        Decision(2, 2, 2, 90, 0, None, ()),
        Decision(4, 1, 4, 200, 0, None, (4, 5)),
    ]
    a, b = Replica(plan, 400), Replica(plan, 400)
    for d in decs:
        a.insert(d)
        b.insert(d)
    a.advance_to(300)
    for _ in range(300):
        b.step()
    assert np.array_equal(a.X, b.X)
    assert np.array_equal(a.history(0, 300), b.history(0, 300))
    assert a.state.beta_ramp == b.state.beta_ramp and a.state.beta_ramp[3] == 2.0
    assert a.state.scale[3, 4] == 0.5 and a.state.scale[0, 1] == 3.0


def test_pair_scaled_beta_ramp_follows_the_oracle():
    """beta scaled inside a subset, ramped (exp/log in the kernel) and then constant: replica
    steps against the oracle's, whose beta comes from :meth:`MissionState.beta` (numpy)."""
    from refswarm.agents.plan import apply_decision
    from tests.dynamics import team_reference_oracle as oracle

    for dim in (2, 3):
        plan = _plan(dim, _team(dim)[:6])
        rep = Replica(plan, 100)
        dec = Decision(3, 1, 3, 5, 0, None, (1, 2, 3))
        rep.insert(dec)
        X, M = plan.X0.copy(), plan.initial_state()
        for k in range(70):
            if k == 5:
                M = apply_decision(M, dec, plan)
            rep.step()
            X, acc = oracle.rk4_step(X, k, M, plan)
            _close(rep.X, X)
            _close(rep.acc, acc)
        assert not M._uniform and M.scale_ramp is not None and M.scale[0, 2] == 3.0


def test_replica_with_every_trajectory_type_follows_the_oracle():
    """A 2-D team of every type (a Python-only one included) and a 3-D team: 20 replica steps
    against 20 steps of the numpy oracle, whose desired terms come from the Python classes."""
    from tests.dynamics import team_reference_oracle as oracle

    for dim in (2, 3):
        plan = _plan(dim, _team(dim))
        rep = Replica(plan, 30)
        X, M = plan.X0.copy(), plan.initial_state()
        for k in range(20):
            rep.step()
            X, acc = oracle.rk4_step(X, k, M, plan)
            _close(rep.X, X)
            _close(rep.acc, acc)
