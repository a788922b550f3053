"""The route task: a ground station's mission for the team, applied identically by every replica."""

import numpy as np

from refswarm.agents.plan import Action, TaskDef, TeamPlan
from refswarm.agents.replica import PENDING, REPLAYED, Replica
from refswarm.agents.route_task import ROUTE_TASK, formation
from refswarm.comms.messages import Codec, Decision, Route, run_key, run_tag
from refswarm.dynamics.team_reference import ReferenceParameters
from refswarm.dynamics.trajectories import Line, Offset

SLOTS = np.array([[0.0, 2.0], [2.0, 0.0], [0.0, -2.0], [-2.0, 0.0]])  # a diamond, 2 m
CODEC = Codec(run_key("route", 1), run_tag("route"))


def _slot_plan(speed_max=None, accel_max=None) -> TeamPlan:
    """Four references on formation slots of one line (docs/ch10-cooperative.md §1.2)."""
    n = 4
    params = ReferenceParameters(zeta=np.full(n, 0.9), omega0=np.full(n, 0.7),
                                 speed_max=speed_max, accel_max=accel_max)  # fmt: skip
    path = Line(np.zeros(2), np.array([0.5, 0.0]))
    trajs = tuple(Offset(path, SLOTS[i]) for i in range(n))
    X0 = np.zeros((n, 4))
    X0[:, :2] = SLOTS
    X0[:, 2] = 0.5
    tasks = {1: TaskDef(1, "line", (Action("all", lambda i, p: trajs[i]),))}
    return TeamPlan((1, 2, 3, 4), 0.01, params, 0.5, np.zeros((0, 2)), X0, trajs, tasks)


def _route_decision(tick=1000) -> Decision:
    route = Route(((20.0, 10.0), (30.0, -5.0)), (2.0, 0.0), (2.0, 1.0))
    return CODEC.decode(CODEC.encode(Decision(1, 1, ROUTE_TASK, tick, route=route)))


def test_every_vehicle_follows_the_route_with_its_formation_offset():
    plan = _slot_plan()
    rep = Replica(plan, 3000)
    dec = _route_decision()
    rep.advance_to(1000)
    assert rep.insert(dec) == PENDING
    centre, offsets = formation(rep.current_state(), 10.0)
    assert np.allclose(centre, [5.0, 0.0]) and np.allclose(offsets, SLOTS)
    rep.advance_to(1001)
    t_end = 10.0 + 2.0 + 60.0  # blend, legs (15/8 L / v), hold: long done
    rep.advance_to(int(t_end / plan.dt))
    P, V, _ = rep.state.desired(t_end)
    assert np.allclose(P, np.array([30.0, -5.0]) + SLOTS, atol=1e-12)  # last waypoint + slot
    assert np.allclose(V, 0.0)
    # the references got there, the collision forces (10.7) acting: within 5 cm of the slot
    err = np.linalg.norm(rep.positions() - (np.array([30.0, -5.0]) + SLOTS), axis=1)
    assert err.max() < 0.05, err
    # on the way, the first waypoint was held 2 s with the formation kept
    path = rep.state.traj[0].new.base  # Blend -> Offset -> WaypointRoute
    arrive, leave = path.arrival(1)
    assert leave - arrive == 2.0
    P1, _, _ = rep.state.desired(0.5 * (arrive + leave))
    assert np.allclose(P1, np.array([20.0, 10.0]) + SLOTS)


def test_a_late_route_decision_gives_the_same_bits_as_one_on_time():
    plan = _slot_plan(speed_max=1.5, accel_max=0.8)
    dec = _route_decision(800)
    on_time, late = Replica(plan, 3000), Replica(plan, 3000)
    on_time.advance_to(800)
    on_time.insert(dec)
    on_time.advance_to(2500)
    late.advance_to(1300)  # received 5 s after its stamp
    assert late.insert(dec) == REPLAYED
    late.advance_to(2500)
    assert np.array_equal(on_time.history(0, 2500), late.history(0, 2500))


def test_route_speed_and_acceleration_are_capped_by_the_team_reference_limits():
    """A short leg (3 m) is slowed to the acceleration limit, a long one (20 m) to the speed
    limit; the decision asked for 2 m/s."""
    plan = _slot_plan(speed_max=1.0, accel_max=0.2)
    rep = Replica(plan, 3000)
    rep.advance_to(1000)
    route = Route(((8.0, 0.0), (28.0, 0.0)), (0.0, 0.0), (2.0, 2.0))
    rep.insert(Decision(1, 1, ROUTE_TASK, 1000, route=route))
    rep.advance_to(1001)
    vmax = amax = 0.0
    for k in range(1200, 9000, 2):  # after the 2 s blend
        _, V, A = rep.state.desired(k * plan.dt)
        vmax = max(vmax, float(np.max(np.linalg.norm(V, axis=1))))
        amax = max(amax, float(np.max(np.linalg.norm(A, axis=1))))
    assert 0.999 < vmax <= 1.0 + 1e-9 and 0.199 < amax <= 0.2 + 1e-9, (vmax, amax)


def test_a_route_of_the_wrong_dimension_or_task_is_ignored_by_every_replica():
    plan = _slot_plan()
    ref = Replica(plan, 3000)
    ref.advance_to(1500)
    for dec in (
        Decision(1, 1, ROUTE_TASK, 1000, route=Route(((1.0, 2.0, 3.0),), (0.0,), (1.0,))),
        Decision(1, 2, 7, 1000, route=Route(((1.0, 2.0),), (0.0,), (1.0,))),
    ):
        rep = Replica(plan, 3000)
        rep.advance_to(1200)
        rep.insert(dec)
        rep.advance_to(1500)
        assert np.array_equal(rep.X, ref.X)


def test_a_route_for_some_vehicles_moves_them_about_their_own_centre():
    plan = _slot_plan()
    rep = Replica(plan, 3000)
    rep.advance_to(1000)
    before = rep.current_state()
    route = Route(((20.0, 0.0),), (0.0,), (2.0,))
    rep.insert(Decision(1, 1, ROUTE_TASK, 1000, vehicles=(1, 2), route=route))
    rep.advance_to(1001)
    t = 60.0
    P, _, _ = rep.state.desired(t)
    Pb, _, _ = before.desired(t)
    c12 = SLOTS[:2].mean(axis=0)
    assert np.allclose(P[:2], np.array([20.0, 0.0]) + SLOTS[:2] - c12)
    assert np.array_equal(P[2:], Pb[2:])  # vehicles 3 and 4 keep their line
