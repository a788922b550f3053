"""A team mission without sockets: a mission compiled into a route, the Master's navigator
asking for it on a mission start, and the team's progress reported as PX4 reports a mission's."""

from __future__ import annotations

import math

from refswarm.comms.mavlink.geodesy import to_global
from refswarm.comms.mavlink.missions import MissionItem
from refswarm.comms.mavlink.navigator import Navigator, Target, VehicleState
from refswarm.comms.mavlink.parameters import ParameterTable
from refswarm.comms.mavlink.protocol import mavlink
from refswarm.comms.mavlink.team_mission import TeamProgress, compile_route

M = mavlink
HOME = (47.397742, 8.545594, 488.0)
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def _at(ned, command=M.MAV_CMD_NAV_WAYPOINT, p1=0.0, p2=0.0) -> MissionItem:
    lat, lon, alt = to_global(HOME, ned)
    return MissionItem(command, REL, p1, p2, 0.0, math.nan, round(lat * 1e7), round(lon * 1e7),
                       alt - HOME[2])  # fmt: skip


ITEMS = [
    MissionItem(M.MAV_CMD_NAV_TAKEOFF, REL, z=5.0),  # no position: climb where the team is
    MissionItem(M.MAV_CMD_DO_CHANGE_SPEED, REL, 1.0, 2.0),
    _at((10.0, 0.0, -8.0), p1=3.0, p2=1.0),  # hold 3 s, acceptance 1 m
    _at((5.0, 5.0, -8.0), M.MAV_CMD_NAV_LOITER_TIME, p1=4.0),
    MissionItem(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, REL),
    _at((50.0, 0.0, -8.0)),  # after the end of the route: not flown
]


def _close(a, b, tol=2e-2) -> bool:
    return len(a) == len(b) and all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def test_a_mission_becomes_a_route_in_the_team_frame():
    got = compile_route(ITEMS, 0, HOME, 3, (1.0, 1.0, 2.0), 5.0, 10.0)
    r = got.route
    want = [(1.0, 1.0, 5.0), (10.0, 0.0, 8.0), (5.0, 5.0, 8.0), (0.0, 0.0, 8.0)]  # z up
    assert all(_close(p, q) for p, q in zip(r.points, want, strict=True)), r.points
    assert r.holds == (0.0, 3.0, 4.0, 0.0)
    assert r.speeds == (5.0, 2.0, 2.0, 2.0)  # MPC_XY_CRUISE, then DO_CHANGE_SPEED
    assert got.seqs == (0, 2, 3, 4) and got.radii == (10.0, 1.0, 10.0, 10.0)
    assert not got.forever
    # from item 3 on (MISSION_START / set current), in a 2-D team (its own altitude)
    flat = compile_route(ITEMS, 3, HOME, 2, (1.0, 1.0), 5.0, 10.0)
    assert _close(flat.route.points[0], (5.0, 5.0)) and _close(flat.route.points[1], (0.0, 0.0))
    assert flat.seqs == (3, 4)


def test_a_mission_without_a_waypoint_is_refused():
    speed_only = [MissionItem(M.MAV_CMD_DO_CHANGE_SPEED, REL, 1.0, 2.0)]
    assert "no waypoint" in compile_route(speed_only, 0, HOME, 3, (0.0, 0.0, 0.0), 5.0, 10.0)
    assert "no waypoint" in compile_route(ITEMS, 6, HOME, 3, (0.0, 0.0, 0.0), 5.0, 10.0)


def _master(mode="mission") -> Navigator:
    nav = Navigator(ParameterTable(), HOME, team_reference=True, mode=mode)
    nav.team_mission = True
    nav.state = VehicleState(0.0, (0.0, 0.0, -10.0), (0.0, 0.0, 0.0))
    return nav


def test_the_master_asks_for_the_team_on_a_start_not_on_an_upload_in_hold():
    nav = _master("hold")
    nav.set_mission(ITEMS)
    assert not [e for e in nav.events if e[0] == "team_start"]  # an upload in Hold: nothing
    assert nav.start_mission() == ""
    assert [e for e in nav.events if e[0] == "team_start"] == [("team_start", 0)]
    # in Mission mode the Master flies the team reference, not the mission itself
    ref = Target((3.0, 4.0, -10.0), source="team")
    assert nav.update(0.02, 0.02, nav.state, ref) is ref
    # a second start while the team flies it changes nothing (MAVSDK: upload, then start)
    nav.events.clear()
    assert nav.start_mission() == ""
    assert not [e for e in nav.events if e[0] == "team_start"]
    # an upload while in Mission mode is flown at once (PX4: "Mission changed")
    nav.set_mission(list(ITEMS))
    assert ("team_start", 0) in nav.events
    # without team_mission (any other vehicle) a mission is flown by the vehicle itself
    alone = Navigator(ParameterTable(), HOME, team_reference=True, mode="mission")
    alone.state = nav.state
    alone.set_mission(ITEMS)
    assert not [e for e in alone.events if e[0] == "team_start"]
    assert alone.update(0.02, 0.02, alone.state, ref).source == "mission"


def test_progress_follows_the_team_centre_with_acceptance_and_hold():
    nav = _master()
    nav.set_mission(ITEMS)
    team = compile_route(ITEMS, 0, HOME, 3, (0.0, 0.0, 10.0), 5.0, 10.0)
    prog = TeamProgress(team, nav)
    nav.events.clear()
    prog.update((0.0, 0.0, 10.0), 0.0)  # 5 m above the takeoff point: not there
    assert not nav.events
    prog.update((0.0, 0.0, 5.5), 1.0)  # within NAV_MC_ALT_RAD (0.8 m): takeoff reached
    assert ("reached", 0) in nav.events and nav.mission_current == 2  # the speed item too
    nav.events.clear()
    prog.update((8.5, 0.0, 8.0), 2.0)  # 1.5 m off, acceptance 1 m
    prog.update((9.2, 0.0, 8.0), 3.0)  # inside: the 3 s hold starts
    prog.update((9.9, 0.0, 8.0), 5.9)
    assert not nav.events
    prog.update((10.0, 0.0, 8.0), 6.0)
    assert nav.events == [("reached", 2), ("current", 3)]
    prog.update((5.0, 5.0, 8.0), 7.0)
    prog.update((5.0, 5.0, 8.0), 11.0)
    prog.update((0.0, 0.0, 8.0), 12.0)  # the return: over home, the team holds there
    assert [e for e in nav.events if e[0] == "reached"][-2:] == [("reached", 3), ("reached", 4)]
    assert prog.done and nav.mission_current == 5 and not nav.mission_done


def test_a_new_upload_or_a_clear_ends_the_progress_report():
    nav = _master()
    nav.set_mission(ITEMS)
    prog = TeamProgress(compile_route(ITEMS, 0, HOME, 3, (0.0, 0.0, 5.0), 5.0, 10.0), nav)
    nav.set_mission([])  # MISSION_CLEAR_ALL
    nav.events.clear()
    prog.update((0.0, 0.0, 5.0), 1.0)  # at the first waypoint, but the mission is gone
    assert prog.done and not nav.events


def test_do_items_after_the_last_waypoint_complete_the_mission():
    """MAVSDK sends a speed change after a waypoint: the team's mission still finishes."""
    items = [_at((4.0, 0.0, -8.0), p2=1.0), MissionItem(M.MAV_CMD_DO_CHANGE_SPEED, REL, 1.0, 3.0)]
    nav = _master()
    nav.set_mission(items)
    prog = TeamProgress(compile_route(items, 0, HOME, 3, (0.0, 0.0, 8.0), 5.0, 10.0), nav)
    prog.update((4.0, 0.0, 8.0), 1.0)
    assert prog.done and nav.mission_done and ("reached", 1) in nav.events
