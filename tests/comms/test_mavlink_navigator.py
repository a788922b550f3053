"""Flight modes without sockets: the navigator driven by a vehicle that tracks its target.

The "plant" here follows the target exactly (position and velocity), with the ground at
z = 0, so these tests check what the navigator COMMANDS (the target), before any vehicle
dynamics: takeoff height and climb rate, the landing sequence, missions, RTL, offboard caps.
"""

from __future__ import annotations

import math

import pytest

from refswarm.comms.mavlink.commands import Command, CommandHandler
from refswarm.comms.mavlink.geodesy import to_global
from refswarm.comms.mavlink.missions import MissionItem, MissionProtocol
from refswarm.comms.mavlink.navigator import Navigator, Target, VehicleState
from refswarm.comms.mavlink.offboard import Envelope, OffboardTracker, parse_local
from refswarm.comms.mavlink.parameters import ParameterTable
from refswarm.comms.mavlink.protocol import MASK_VELOCITY, mavlink, new_mav
from refswarm.comms.mavlink.telemetry import StatusTexts

M = mavlink
HOME = (47.397742, 8.545594, 488.0)
DT = 0.02


class Sim:
    """A navigator and a perfectly tracking vehicle (ground at z = 0)."""

    def __init__(self, position=(0.0, 0.0, 0.0), armed=True, mode="hold", **params):
        self.params = ParameterTable()
        self.params.preset(params)
        self.nav = Navigator(self.params, HOME, team_reference=False, mode=mode, armed=armed)
        self.st = VehicleState(0.0, tuple(position), (0.0, 0.0, 0.0))
        self.nav.state = self.st
        self.nav.hold_here(mode)
        self.t = 0.0
        self.log: list[tuple[float, Target, int]] = []
        self.missions = MissionProtocol(new_mav(1, 1)[0], 1)
        self.handler = CommandHandler(self.nav, None, self.missions, HOME, lambda: False,
                                      lambda: None)  # fmt: skip

    def run(self, seconds: float, until=None) -> Target:
        tg = None
        for _ in range(int(round(seconds / DT))):
            self.t += DT
            tg = self.nav.update(DT, self.t, self.st, Target(self.st.position))
            self.log.append((self.t, tg, self.nav.landed_state))
            if self.nav.armed:
                p, v = list(tg.position), list(tg.velocity)
                if p[2] > 0.0:
                    p[2], v[2] = 0.0, 0.0
                self.st = VehicleState(self.t, tuple(p), tuple(v), (0.0, 0.0, tg.yaw))
            if until is not None and until(self):
                break
        return tg

    def command(self, cmd: int, *params: float, frame=M.MAV_FRAME_GLOBAL, is_int=False) -> int:
        p = tuple(float(v) for v in params) + (math.nan,) * (7 - len(params))
        return self.handler.execute(Command(cmd, p, frame, is_int))[0]


def _events(nav, kind):
    return [e for e in nav.events if e[0] == kind]


def test_takeoff_reaches_mis_takeoff_alt_exactly_and_reports_landed_states():
    sim = Sim(MIS_TAKEOFF_ALT=3.7, MPC_TKO_SPEED=1.2)
    sim.run(0.5)
    assert sim.nav.landed_state == M.MAV_LANDED_STATE_ON_GROUND  # armed, resting
    assert sim.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    sim.run(15.0, until=lambda s: s.nav.mode == "hold")
    tg = sim.run(2.0)
    assert tg.position[2] == -3.7 and sim.st.position[2] == -3.7
    climb = [-tg.velocity[2] for _t, tg, _ls in sim.log]
    assert max(climb) <= 1.2 + 1e-9 and max(climb) == pytest.approx(1.2)
    states = [ls for _t, _tg, ls in sim.log]
    assert M.MAV_LANDED_STATE_TAKEOFF in states and states[-1] == M.MAV_LANDED_STATE_IN_AIR


def test_takeoff_when_already_higher_keeps_the_altitude():
    sim = Sim(position=(0.0, 0.0, -10.0))
    assert sim.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    sim.run(3.0)
    assert min(tg.position[2] for _t, tg, _ls in sim.log) == -10.0
    assert max(tg.position[2] for _t, tg, _ls in sim.log) == -10.0
    assert any("Already higher" in e[1] for e in _events(sim.nav, "text"))


def test_land_descends_at_land_speed_detects_touchdown_and_disarms_on_the_ground():
    sim = Sim(position=(2.0, 1.0, -8.0), MPC_LAND_SPEED=0.8, COM_DISARM_LAND=1.0)
    assert sim.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    sim.run(40.0, until=lambda s: not s.nav.armed)
    assert not sim.nav.armed and sim.st.position == (2.0, 1.0, 0.0)
    low = [tg.velocity[2] for _t, tg, _ls in sim.log if -tg.position[2] < 4.0]
    assert max(low) == pytest.approx(0.8)  # below MPC_LAND_ALT2: MPC_LAND_SPEED
    assert max(tg.velocity[2] for _t, tg, _ls in sim.log) <= 1.5 + 1e-9  # MPC_Z_VEL_MAX_DN
    t_land = next(t for t, _tg, ls in sim.log if ls == M.MAV_LANDED_STATE_ON_GROUND)
    assert sim.log[-1][0] - t_land == pytest.approx(1.0, abs=2 * DT)  # COM_DISARM_LAND
    assert any(e[1] == "Landing detected" for e in _events(sim.nav, "text"))


def test_mission_mode_without_a_mission_is_refused():
    sim = Sim(position=(0.0, 0.0, -5.0))
    assert sim.handler.set_mode(4, 4) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert sim.nav.mode == "hold"
    tg = sim.run(1.0)
    assert tg.position == (0.0, 0.0, -5.0)


def _item(cmd, north=0.0, east=0.0, alt=5.0, p1=0.0, p2=0.0):
    lat, lon, _ = to_global(HOME, (north, east, 0.0))
    return MissionItem(cmd, 6, p1, p2, 0.0, math.nan, round(lat * 1e7), round(lon * 1e7), alt)


def test_a_mission_flies_takeoff_waypoints_loiter_speed_and_land_in_order():
    sim = Sim(NAV_ACC_RAD=0.5, MPC_XY_CRUISE=4.0)
    sim.nav.events.clear()
    mission = [
        _item(M.MAV_CMD_NAV_TAKEOFF, alt=4.0),
        _item(M.MAV_CMD_NAV_WAYPOINT, 10.0, 0.0, 4.0),
        MissionItem(M.MAV_CMD_DO_CHANGE_SPEED, 2, 1.0, 2.0, -1.0, 0.0),
        _item(M.MAV_CMD_NAV_LOITER_TIME, 10.0, 8.0, 6.0, p1=2.0),
        _item(M.MAV_CMD_NAV_LAND, 0.0, 8.0, 0.0),
    ]
    sim.nav.set_mission(mission)
    assert sim.handler.set_mode(4, 4) == M.MAV_RESULT_ACCEPTED
    sim.run(80.0, until=lambda s: not s.nav.armed)
    assert [e[1] for e in _events(sim.nav, "reached")] == [0, 1, 2, 3, 4]
    assert not sim.nav.armed
    # at the land item's point (1e-7 degree resolution: about 1 cm)
    assert sim.st.position[0] == pytest.approx(0.0, abs=0.02)
    assert sim.st.position[1] == pytest.approx(8.0, abs=0.02) and sim.st.position[2] == 0.0
    speeds = [math.hypot(*tg.velocity[:2]) for _t, tg, _ls in sim.log]
    assert max(speeds) == pytest.approx(4.0)  # MPC_XY_CRUISE before DO_CHANGE_SPEED
    t_speed = next(t for t, tg, _ls in sim.log if tg.position[1] > 0.5)
    later = [s for (t, _tg, _ls), s in zip(sim.log, speeds, strict=True) if t > t_speed]
    assert max(later) <= 2.0 + 1e-9
    # the loiter waited 2 s within the acceptance radius of its point
    at = [
        t
        for t, tg, _ls in sim.log
        if math.dist(tg.position[:2], (10.0, 8.0)) <= 0.5 and abs(tg.position[2] + 6.0) < 0.8
    ]
    assert at[-1] - at[0] >= 2.0 - DT


def test_rtl_climbs_to_rtl_return_alt_returns_and_lands_at_home():
    sim = Sim(position=(30.0, -20.0, -5.0), RTL_RETURN_ALT=12.0, COM_DISARM_LAND=0.5)
    assert sim.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
    sim.run(120.0, until=lambda s: not s.nav.armed)
    assert not sim.nav.armed and math.dist(sim.st.position, (0.0, 0.0, 0.0)) < 1e-6
    assert min(tg.position[2] for _t, tg, _ls in sim.log) == -12.0
    # the climb happened before leaving: the first 1 m of travel toward home is at 12 m
    away = next(
        tg
        for _t, tg, _ls in sim.log
        if math.hypot(tg.position[0] - 30.0, tg.position[1] + 20.0) > 1.0
    )
    assert away.position[2] == -12.0


def test_reposition_and_orbit_commands():
    sim = Sim(position=(0.0, 0.0, -10.0))
    lat, lon, _ = to_global(HOME, (20.0, 5.0, 0.0))
    res = sim.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, HOME[2] + 15.0)
    assert res == M.MAV_RESULT_ACCEPTED
    sim.run(30.0)
    assert math.dist(sim.st.position, (20.0, 5.0, -15.0)) < 1e-6
    # COMMAND_INT with a relative-altitude frame
    res = sim.command(M.MAV_CMD_DO_ORBIT, 5.0, 2.0, 0, math.nan, math.nan, math.nan, math.nan,
                      frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, is_int=True)  # fmt: skip
    assert res == M.MAV_RESULT_ACCEPTED and sim.nav.mode == "orbit"
    tg = sim.run(5.0)
    assert math.dist(tg.position[:2], (20.0, 5.0)) == pytest.approx(5.0)
    assert math.hypot(*tg.velocity[:2]) == pytest.approx(2.0)
    res = sim.command(M.MAV_CMD_DO_ORBIT, 0.2, 2.0)
    assert res == M.MAV_RESULT_DENIED


def test_offboard_velocity_is_capped_by_mpc_xy_vel_max_and_z_limits():
    params = ParameterTable()
    params.preset({"MPC_XY_VEL_MAX": 2.0, "MPC_Z_VEL_MAX_UP": 1.0})
    tracker = OffboardTracker(lambda: (params["MPC_XY_VEL_MAX"], params["MPC_Z_VEL_MAX_UP"],
                                       params["MPC_Z_VEL_MAX_DN"], 3.0, 4.0))  # fmt: skip
    mav = new_mav(245, 190)[0]
    st = VehicleState(0.0, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), (0.0, 0.0, math.pi / 2))
    # BODY_NED: 5 m/s forward with the nose east, 3 m/s up
    msg = mav.set_position_target_local_ned_encode(
        0, 1, 1, M.MAV_FRAME_BODY_NED, MASK_VELOCITY, 0, 0, 0, 5.0, 0.0, -3.0, 0, 0, 0, 0, 0
    )
    sp = parse_local(msg, Envelope(), st.position, st.attitude[2])
    tracker.reset(st.position, st.velocity, st.attitude)
    tracker.accept(sp, True, st)
    vs = [tracker.target(0.01)[1] for _ in range(200)]  # 2 s
    # reached at MPC_ACC_HOR (3 m/s^2), never beyond the caps
    assert vs[9][1] == pytest.approx(0.3) and max(v[1] for v in vs) == pytest.approx(2.0)
    v = vs[-1]
    assert v[0] == pytest.approx(0.0, abs=1e-9) and v[1] == pytest.approx(2.0)  # east, capped
    assert v[2] == pytest.approx(-1.0)
    params.set("MPC_XY_VEL_MAX", 3.0)  # a PARAM_SET acts at the next steps
    vs = [tracker.target(0.01)[1] for _ in range(100)]
    assert vs[-1][1] == pytest.approx(3.0)


def test_statustext_dedup_never_crowds_out_state_changes():
    texts = StatusTexts(per_s=5.0)
    now = 0.0
    sent = []
    for k in range(500):  # 5 s of 100 Hz rejected setpoints
        now = k * 0.01
        texts.post("Setpoint rejected: frame 11 unsupported", M.MAV_SEVERITY_WARNING, now)
        if k == 250:
            texts.post("Offboard setpoints lost: failsafe HOLD", M.MAV_SEVERITY_WARNING, now,
                       essential=True)  # fmt: skip
            texts.post("Mode HOLD", M.MAV_SEVERITY_INFO, now, essential=True)
        sent += [(now, t) for _s, t in texts.take(now)]
    assert [t for _n, t in sent].count("Setpoint rejected: frame 11 unsupported") == 1
    assert (2.5, "Offboard setpoints lost: failsafe HOLD") in sent and (2.5, "Mode HOLD") in sent
    assert texts.suppressed == 499
