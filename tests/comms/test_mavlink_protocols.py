"""The endpoint's microservices over real UDP with a pymavlink client, driven in-process.

COMMAND_INT for every command COMMAND_LONG accepts (each answered by one COMMAND_ACK),
telemetry streams with SET/GET_MESSAGE_INTERVAL, TIMESYNC and PING replies, global-frame
setpoints, one visible refusal per unsupported setpoint kind, and fuzzed parameter and mission
traffic after which the vehicle still flies and the protocols still work.
"""

from __future__ import annotations

import math
import random

import pytest
from test_mavlink_endpoint import HOVER, TEAM, Client

from refswarm.comms.mavlink.endpoint import EndpointConfig, VehicleEndpoint
from refswarm.comms.mavlink.geodesy import to_global
from refswarm.comms.mavlink.protocol import MASK_POSITION, mavlink
from refswarm.comms.mavlink.telemetry import DEFAULT_RATES

M = mavlink
HOME = (47.397742, 8.545594, 488.0)


@pytest.fixture
def link():
    ep = VehicleEndpoint(EndpointConfig(system_id=1, bind=("127.0.0.1", 0), destinations=(),
                                        team_reference=False, mode="hold"))  # fmt: skip
    cl = Client(ep)
    try:
        yield ep, cl
    finally:
        cl.close()
        ep.close()


def _acks(msgs):
    return [(m.command, m.result) for m in msgs if m.get_type() == "COMMAND_ACK"]


def _int(cl, cmd, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0, frame=6, comp=1):
    cl.send(cl.mav.command_int_encode(1, comp, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z))


def test_command_int_for_everything_command_long_accepts(link):
    ep, cl = link
    ep.service(0.0, HOVER, TEAM)
    lat, lon, _ = to_global(HOME, (20.0, 5.0, 0.0))
    x, y = round(lat * 1e7), round(lon * 1e7)
    nan = math.nan
    cases = [
        ((M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GPS_RAW_INT, 100_000),
         M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GPS_RAW_INT), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_COMPONENT_ARM_DISARM, 1), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_DO_SET_MODE, 1, 4, 4), M.MAV_RESULT_TEMPORARILY_REJECTED),  # no mission
        ((M.MAV_CMD_DO_SET_MODE, 1, 3, 0), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, 0, 0, 12.0), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_DO_REPOSITION, -1, 1, 0, nan, x, y, 12.0), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0, -1), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_DO_ORBIT, 4.0, 1.0, 0, nan, x, y, 12.0), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_NAV_RETURN_TO_LAUNCH,), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_NAV_LAND, 0, 0, 0, nan, 0, 0, nan), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_DO_LAND_START,), M.MAV_RESULT_UNSUPPORTED),
        ((12345,), M.MAV_RESULT_UNSUPPORTED),
        ((M.MAV_CMD_COMPONENT_ARM_DISARM, 0), M.MAV_RESULT_DENIED),  # in the air
    ]  # fmt: skip
    modes = []
    for args, _ in cases:
        _int(cl, *args)
        ep.service(0.01 * (len(modes) + 1), HOVER, TEAM)
        modes.append(ep.mode)
    msgs = cl.received()
    assert _acks(msgs) == [(args[0], result) for args, result in cases]
    acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
    assert all((a.target_system, a.target_component) == (245, 190) for a in acks)
    assert modes[6:13] == ["posctl", "takeoff", "hold", "hold", "orbit", "rtl", "land"]
    interval = next(m for m in msgs if m.get_type() == "MESSAGE_INTERVAL")
    assert (interval.message_id, interval.interval_us) == (M.MAVLINK_MSG_ID_GPS_RAW_INT, 100_000)
    assert any(m.get_type() == "AUTOPILOT_VERSION" for m in msgs)
    # a command for another component gets no ACK and does nothing
    _int(cl, M.MAV_CMD_DO_SET_MODE, 1, 4, 3, comp=99)
    ep.service(1.0, HOVER, TEAM)
    assert _acks(cl.received()) == [] and ep.mode == "land"


def test_telemetry_streams_timesync_and_ping(link):
    ep, cl = link
    cl.send(cl.mav.timesync_encode(0, 123_456_789))  # (the client becomes a peer)
    cl.send(cl.mav.ping_encode(42, 7, 0, 0))
    for k in range(0, 241):
        ep.service(0.005 * k, HOVER, TEAM)
    msgs = cl.received()
    kinds = {m.get_type() for m in msgs}
    for name, rate in DEFAULT_RATES.items():
        if rate > 0:
            assert name in kinds, name
    ts = [m for m in msgs if m.get_type() == "TIMESYNC"]
    assert len(ts) == 1 and ts[0].ts1 == 123_456_789 and ts[0].tc1 > 0
    ping = [m for m in msgs if m.get_type() == "PING"]
    assert len(ping) == 1 and (ping[0].seq, ping[0].target_system) == (7, 245)
    gps = next(m for m in msgs if m.get_type() == "GPS_RAW_INT")
    lat, lon, alt = to_global(HOME, HOVER.position)
    assert gps.fix_type == 3 and gps.lat == round(lat * 1e7) and gps.alt == round(alt * 1000)
    altitude = next(m for m in msgs if m.get_type() == "ALTITUDE")
    assert altitude.altitude_relative == pytest.approx(10.0)
    sys_status = next(m for m in msgs if m.get_type() == "SYS_STATUS")
    assert sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    # stop a stream, then GET_MESSAGE_INTERVAL says so
    cl.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, -1)
    cl.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD)
    for k in range(241, 481):
        ep.service(0.005 * k, HOVER, TEAM)
    msgs = cl.received()
    assert not any(m.get_type() == "VFR_HUD" for m in msgs)
    (iv,) = [m for m in msgs if m.get_type() == "MESSAGE_INTERVAL"]
    assert iv.interval_us == -1


def test_global_setpoints_and_one_visible_refusal_per_unsupported_kind(link):
    ep, cl = link
    ep.service(0.0, HOVER, TEAM)
    lat, lon, _ = to_global(HOME, (7.0, -3.0, 0.0))
    for k in range(50):  # terrain-relative altitude is not supported: 50 refused
        cl.send(cl.mav.set_position_target_global_int_encode(
            0, 1, 1, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, MASK_POSITION,
            round(lat * 1e7), round(lon * 1e7), 6.0, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
        ep.service(0.01 * (k + 1), HOVER, TEAM)
    cl.send(cl.mav.set_position_target_global_int_encode(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MASK_POSITION,
        round(lat * 1e7), round(lon * 1e7), 6.0, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    ep.service(0.6, HOVER, TEAM)
    cl.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    tg = ep.service(0.61, HOVER, TEAM)
    assert ep.mode == "offboard" and tg.position == pytest.approx((7.0, -3.0, -6.0), abs=0.02)
    assert ep.stats["rejected"] == 50
    texts = [m.text for m in cl.received() if m.get_type() == "STATUSTEXT"]
    assert sum("rejected" in t for t in texts) == 1  # once, not 50 times
    assert "Mode OFFBOARD" in texts


def test_fuzzed_parameter_and_mission_traffic_leaves_the_vehicle_flying(link):
    ep, cl = link
    rng = random.Random(15)
    mav = cl.mav
    names = [b"MPC_XY_VEL_MAX", b"NAV_ACC_RAD", b"NO_SUCH", b"\xff\xfe", b"", b"COM_OBL_RC_ACT"]

    def junk():
        k = rng.randrange(9)
        seq = rng.choice([0, 1, 2, 5, 65535, rng.randrange(100)])
        if k == 0:
            return mav.mission_count_encode(1, 1, rng.choice([0, 1, 3, 499, 501, 65535]), 0)
        if k == 1:
            return mav.mission_item_int_encode(
                1, 1, seq, rng.choice([0, 2, 3, 6, 1, 99]), rng.choice([16, 22, 21, 183, 0]),
                0, 1, rng.choice([0.0, math.nan, -1.0, 1e9]), 0, 0, math.nan,
                rng.randrange(-2**31, 2**31), rng.randrange(-2**31, 2**31),
                rng.choice([5.0, math.inf, -1e6]), rng.choice([0, 1, 2, 255]))  # fmt: skip
        if k == 2:
            return mav.mission_request_int_encode(1, 1, seq, rng.choice([0, 1, 7]))
        if k == 3:
            return mav.mission_request_list_encode(1, 1, rng.choice([0, 1, 2, 200]))
        if k == 4:
            return mav.mission_set_current_encode(1, 1, seq)
        if k == 5:
            return mav.mission_clear_all_encode(1, 1, rng.choice([0, 255, 9]))
        if k == 6:
            return mav.param_set_encode(1, 1, rng.choice(names),
                                        rng.choice([1.0, -5.0, math.nan, 1e30, 3.0]),
                                        rng.choice([9, 6, 0, 200]))  # fmt: skip
        if k == 7:
            return mav.param_request_read_encode(1, 1, rng.choice(names),
                                                 rng.choice([-1, 0, 24, 25, 32767]))  # fmt: skip
        return mav.mission_ack_encode(1, 1, rng.randrange(16), 0)

    for k in range(1500):
        cl.send(junk())
        if k % 10 == 9:
            tg = ep.service(0.005 * k, HOVER, TEAM)
            assert tg.source == "hold" and tg.position == HOVER.position  # still holding
        if k % 300 == 299:
            cl.received()
    assert ep.stats["mission_refused"] > 50
    assert ep.params["MPC_XY_VEL_MAX"] in (1.0, 3.0, 12.0)  # only in-range values were taken
    assert all(math.isfinite(v) for v in ep.params.values.values())
    cl.received()
    # the protocols still work: a clean upload of a 2-item mission is accepted and listed
    now = 10.0
    cl.send(mav.mission_count_encode(1, 1, 2, 0))
    for seq in range(3):
        now += 0.01
        ep.service(now, HOVER, TEAM)
        reqs = [m for m in cl.received() if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK")]
        if seq == 2:
            break
        assert reqs[-1].get_type() == "MISSION_REQUEST_INT" and reqs[-1].seq == seq
        cl.send(mav.mission_item_int_encode(1, 1, seq, 6, 16, 0, 1, 0, 0, 0, math.nan,
                                            473977420 + 100 * seq, 85455940, 5.0, 0))  # fmt: skip
    assert reqs[-1].get_type() == "MISSION_ACK" and reqs[-1].type == M.MAV_MISSION_ACCEPTED
    assert len(ep.missions.items) == 2


def test_a_mode_switch_right_after_an_upload_sees_the_new_mission(link):
    """MAVSDK uploads, then switches to Mission at once: both may arrive in one poll."""
    ep, cl = link
    ep.service(0.0, HOVER, TEAM)
    cl.send(cl.mav.mission_count_encode(1, 1, 1, 0))
    ep.poll(0.001)
    cl.send(cl.mav.mission_item_int_encode(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, math.nan,
                                           473977420, 85455940, 10.0, 0))  # fmt: skip
    cl.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 4)
    ep.poll(0.002)  # no service() in between
    assert _acks(cl.received()) == [(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED)]
    assert ep.mode == "mission"
