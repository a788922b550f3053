"""The vehicle endpoint in-process: type masks, offboard rules, envelope, whitelist, parsing.

The client here is pymavlink itself over a UDP socket (packing real MAVLink 2 messages); the
endpoint is driven with an explicit clock, so these tests are deterministic.
"""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest

from refswarm.comms.mavlink.endpoint import EndpointConfig, Target, VehicleEndpoint, VehicleState
from refswarm.comms.mavlink.protocol import (
    MASK_ACCELERATION,
    MASK_POSITION,
    MASK_POSITION_VELOCITY,
    MASK_POSITION_VELOCITY_ACCELERATION,
    MASK_POSITION_YAW,
    MASK_VELOCITY,
    DatagramParser,
    mavlink,
    new_mav,
    pack,
    px4_custom_mode,
    signing_key,
)

HOVER = VehicleState(0.0, (1.0, 2.0, -10.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.3))
TEAM = Target((5.0, 5.0, -10.0), source="team")


class Client:
    """A pymavlink packer on its own UDP socket (system 245, component 190, as MAVSDK)."""

    def __init__(self, endpoint: VehicleEndpoint, sysid: int = 245) -> None:
        self.mav, self.sink = new_mav(sysid, 190)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)  # seconds of telemetry
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.dest = endpoint.address
        self.parser = DatagramParser(new_mav(sysid, 190)[0])

    def send(self, msg) -> None:
        self.sock.sendto(pack(self.mav, self.sink, msg), self.dest)

    def raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.dest)

    def setpoint(self, mask, p=(0, 0, 0), v=(0, 0, 0), a=(0, 0, 0), yaw=0.0, yaw_rate=0.0, sid=1):
        self.send(
            self.mav.set_position_target_local_ned_encode(
                0, sid, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, *p, *v, *a, yaw, yaw_rate
            )
        )

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(1, 1, cmd, 0, *p))

    def received(self):
        out = []
        while True:
            try:
                data, _ = self.sock.recvfrom(4096)
            except TimeoutError:
                return out
            out.extend(self.parser.parse(data))

    def close(self):
        self.sock.close()


@pytest.fixture
def link():
    ep = VehicleEndpoint(
        EndpointConfig(system_id=1, bind=("127.0.0.1", 0), destinations=(), rates={})
    )
    cl = Client(ep)
    try:
        yield ep, cl
    finally:
        cl.close()
        ep.close()


def _step(ep, now, state=HOVER, ref=TEAM):
    return ep.service(now, state, ref)


def _acks(msgs):
    return [(m.command, m.result) for m in msgs if m.get_type() == "COMMAND_ACK"]


def test_outside_offboard_the_team_reference_is_flown_and_setpoints_only_stored(link):
    ep, cl = link
    assert _step(ep, 0.0) == TEAM
    cl.setpoint(MASK_POSITION, p=(9, 9, -9))
    assert _step(ep, 0.01) == TEAM and ep.stats["setpoints"] == 1


def test_offboard_needs_a_flowing_stream_and_loss_holds_position(link):
    ep, cl = link
    _step(ep, 0.0)
    cl.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    _step(ep, 0.01)
    assert _acks(cl.received()) == [(176, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)]
    assert ep.mode == "mission"
    cl.setpoint(MASK_POSITION_YAW, p=(4, -3, -12), yaw=1.0)
    _step(ep, 0.02)
    cl.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    tg = _step(ep, 0.03)
    assert _acks(cl.received()) == [(176, mavlink.MAV_RESULT_ACCEPTED)]
    assert ep.mode == "offboard" and ep.custom_mode == px4_custom_mode(6)
    assert tg.position == (4, -3, -12) and tg.velocity == (0, 0, 0) and tg.yaw == 1.0
    # stream stops at t = 0.02: still offboard at 1.0 s, hold after 1.0 s of silence
    moved = VehicleState(1.0, (3.0, -2.0, -11.5), (0.5, 0.0, 0.0), (0.0, 0.0, 0.9))
    assert _step(ep, 1.0, moved).source == "offboard"
    tg = _step(ep, 1.03, moved)
    assert ep.mode == "hold" and tg.source == "hold"
    assert tg.position == moved.position and tg.yaw == 0.9
    assert ep.custom_mode == px4_custom_mode(4, 3)
    texts = [m.text for m in cl.received() if m.get_type() == "STATUSTEXT"]
    assert any("lost" in t for t in texts)


@pytest.mark.parametrize(
    ("mask", "expect"),
    [
        # position only: velocity and acceleration zero
        (MASK_POSITION, ((7.0, 8.0, -9.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))),
        # position + velocity
        (MASK_POSITION_VELOCITY, ((7.0, 8.0, -9.0), (1.0, -1.0, 0.5), (0.0, 0.0, 0.0))),
        # position + velocity + acceleration
        (
            MASK_POSITION_VELOCITY_ACCELERATION,
            ((7.0, 8.0, -9.0), (1.0, -1.0, 0.5), (0.2, 0.1, 0.0)),
        ),
    ],
)
def test_type_mask_position_combinations(link, mask, expect):
    ep, cl = link
    _step(ep, 0.0)
    cl.setpoint(mask, p=(7, 8, -9), v=(1, -1, 0.5), a=(0.2, 0.1, 0.0), yaw=0.5)
    _step(ep, 0.01)
    cl.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    tg = _step(ep, 0.02)
    assert ep.mode == "offboard"
    np.testing.assert_allclose([tg.position, tg.velocity, tg.acceleration], expect, atol=1e-6)
    assert tg.yaw == HOVER.attitude[2]  # these masks ignore yaw: the current yaw is kept


def test_type_mask_velocity_and_acceleration_integrate_from_the_current_state(link):
    ep, cl = link
    _step(ep, 0.0)
    cl.setpoint(MASK_VELOCITY, v=(1.0, 0.0, -0.5), yaw=0.0)
    _step(ep, 0.0)
    cl.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    _step(ep, 0.0)
    for k in range(1, 51):  # 0.5 s of 10 ms steps, stream kept alive
        if k % 10 == 0:
            cl.setpoint(MASK_VELOCITY, v=(1.0, 0.0, -0.5), yaw=0.0)
        tg = _step(ep, 0.01 * k)
    np.testing.assert_allclose(tg.velocity, (1.0, 0.0, -0.5))
    # velocity reached at MPC_ACC_HOR = 3 m/s^2 (MPC_ACC_UP_MAX = 4 m/s^2 vertically);
    # horizontally the position target is the vehicle's (velocity control, no position hold),
    # vertically it moves with the commanded velocity from the vehicle's altitude
    expect = (1.0 + 1.0 * 0.01, 2.0, -10.0 - 0.5 * (0.5 - 0.0625))
    np.testing.assert_allclose(tg.position, expect, atol=0.01)
    # acceleration only (3135): velocity and position integrate the acceleration
    cl.setpoint(MASK_ACCELERATION, a=(0.0, 2.0, 0.0), yaw=0.0)
    _step(ep, 0.51)
    for k in range(52, 102):
        if k % 10 == 0:
            cl.setpoint(MASK_ACCELERATION, a=(0.0, 2.0, 0.0), yaw=0.0)
        tg = _step(ep, 0.01 * k)
    assert tg.acceleration == (0.0, 2.0, 0.0)
    assert tg.velocity[1] == pytest.approx(1.0, abs=0.03)  # 2 m/s^2 for 0.5 s
    assert tg.velocity[0] == pytest.approx(0.0) and tg.position[2] == pytest.approx(
        HOVER.position[2]
    )


def test_yaw_rate_integrates_when_yaw_is_ignored(link):
    ep, cl = link
    _step(ep, 0.0)
    mask = MASK_POSITION | 1024  # position, yaw ignored, yaw rate used (bit 11 clear)
    cl.setpoint(mask & ~2048, p=(1, 2, -10), yaw_rate=0.4)
    _step(ep, 0.0)
    cl.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    _step(ep, 0.0)
    for k in range(1, 26):
        tg = _step(ep, 0.02 * k)
    assert tg.yaw == pytest.approx(0.3 + 0.4 * 0.5, abs=1e-6)  # float32 yaw rate


def test_nan_inf_and_out_of_envelope_setpoints_are_rejected_counted_and_reported(link):
    ep, cl = link
    _step(ep, 0.0)
    cl.setpoint(MASK_POSITION, p=(math.nan, 0, -5))
    cl.setpoint(MASK_VELOCITY, v=(math.inf, 0, 0))
    cl.setpoint(MASK_POSITION, p=(5000.0, 0, -5))  # 5 km away
    cl.setpoint(MASK_VELOCITY, v=(30.0, 0, 0))  # 30 m/s
    cl.setpoint(MASK_POSITION, p=(0, 0, 5.0))  # 5 m underground
    # NaN in an IGNORED field is fine (PX4 clients send NaN there)
    cl.setpoint(MASK_VELOCITY, p=(math.nan,) * 3, v=(1.0, 0.0, 0.0))
    _step(ep, 0.01)
    assert ep.stats["rejected"] == 5 and ep.stats["setpoints"] == 1
    texts = [m.text for m in cl.received() if m.get_type() == "STATUSTEXT"]
    # one text per distinct reason: the two NaN/inf setpoints share theirs
    assert sum("rejected" in t for t in texts) == 4
    assert any("NaN" in t for t in texts) and any("envelope" in t for t in texts)


def test_attitude_target_is_flown_as_its_acceleration(link):
    ep, cl = link
    _step(ep, 0.0)
    pitch = math.radians(-10.0)  # nose down: accelerate north
    q = [math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]
    cl.send(cl.mav.set_attitude_target_encode(0, 1, 1, 7, q, 0, 0, 0, 0.5))
    _step(ep, 0.0)
    cl.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    tg = _step(ep, 0.0)
    assert ep.mode == "offboard"
    g = 9.81
    np.testing.assert_allclose(
        tg.acceleration, (g * math.sin(-pitch), 0.0, g - g * math.cos(pitch)), atol=1e-6
    )
    # a mask ignoring the attitude AND every rate commands nothing: rejected
    cl.send(cl.mav.set_attitude_target_encode(0, 1, 1, 128 | 7, [1, 0, 0, 0], 0.1, 0, 0, 0.5))
    _step(ep, 0.01)
    assert ep.stats["rejected"] == 1


def test_commands_are_acknowledged_to_the_sender(link):
    ep, cl = link
    _step(ep, 0.0)
    cl.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    cl.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 20_000)
    cl.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)  # disarm in flight: denied
    cl.command(12345)
    cl.command(mavlink.MAV_CMD_REQUEST_MESSAGE, math.nan)
    cl.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, *[math.nan] * 6)  # NaN where unused: ok
    _step(ep, 0.0)
    msgs = cl.received()
    acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
    assert [(a.command, a.result) for a in acks] == [
        (512, 0),
        (511, 0),
        (400, mavlink.MAV_RESULT_DENIED),
        (12345, mavlink.MAV_RESULT_UNSUPPORTED),
        (512, mavlink.MAV_RESULT_DENIED),
        (400, mavlink.MAV_RESULT_ACCEPTED),
    ]
    assert all(a.target_system == 245 and a.target_component == 190 for a in acks)
    assert any(m.get_type() == "AUTOPILOT_VERSION" for m in msgs)
    assert ep.armed
    # ATTITUDE now at 50 Hz: 10 messages in 0.2 s of 5 ms steps
    for k in range(1, 41):
        _step(ep, 0.005 * k)
    n = sum(m.get_type() == "ATTITUDE" for m in cl.received())
    assert 9 <= n <= 11


def test_takeoff_then_land_disarms_on_the_ground(link):
    ep, cl = link
    ground = VehicleState(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    _step(ep, 0.0, ground)
    cl.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 488.0 + 3.0)
    tg = _step(ep, 0.0, ground)
    assert ep.mode == "takeoff"
    for k in range(1, 201):
        tg = _step(ep, 0.01 * k, ground)
    # the climb never exceeds MPC_TKO_SPEED (1.5 m/s); after 2 s it climbs at exactly that
    assert tg.velocity[2] == pytest.approx(-1.5)
    up = VehicleState(3.0, (0.0, 0.0, -3.0), (0.0, 0.0, 0.0))
    for k in range(201, 401):
        tg = _step(ep, 0.01 * k, up)
    assert ep.mode == "hold" and tg.position[2] == -3.0  # exactly the takeoff altitude
    cl.command(mavlink.MAV_CMD_NAV_LAND)
    _step(ep, 4.01, up)
    assert ep.mode == "land"
    for k in range(402, 900):
        _step(ep, 0.01 * k, ground)
    assert not ep.armed
    acks = _acks(cl.received())
    assert (22, 0) in acks and (21, 0) in acks


def test_only_whitelisted_messages_act_and_other_systems_are_ignored(link):
    ep, cl = link
    _step(ep, 0.0)
    cl.send(cl.mav.manual_control_encode(1, 0, 0, 500, 0, 0))  # not whitelisted
    cl.setpoint(MASK_POSITION, p=(1, 1, -5), sid=7)  # for system 7
    cl.send(cl.mav.command_long_encode(7, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0))
    cl.send(cl.mav.command_long_encode(1, 99, 400, 0, 0, 0, 0, 0, 0, 0, 0))  # component 99
    cl.send(cl.mav.param_set_encode(1, 99, b"COM_OF_LOSS_T", 5.0, 9))
    _step(ep, 0.01)
    assert ep.armed and ep.params["COM_OF_LOSS_T"] == 1.0
    assert ep.stats["ignored"] == 1 and ep.stats["setpoints"] == 0
    assert ep.stats["commands"] == 0 and cl.received() == []


def test_a_truncated_datagram_does_not_swallow_the_next():
    mav, sink = new_mav(245, 190)
    good = pack(mav, sink, mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    cut = good[:9]
    # pymavlink's stream parser (one buffer for everything) loses the valid packet
    stream = new_mav(1, 1)[0]
    assert not stream.parse_buffer(cut)
    swallowed = stream.parse_buffer(good) or []
    assert not any(m.get_type() == "COMMAND_LONG" for m in swallowed)
    # the per-datagram parser gets it
    parser = DatagramParser(new_mav(1, 1)[0])
    assert parser.parse(cut) == []
    assert [m.get_type() for m in parser.parse(good)] == ["COMMAND_LONG"]


def test_signing_key_forms():
    assert signing_key("ab" * 32) == bytes([0xAB]) * 32
    assert len(signing_key("correct horse")) == 32
    with pytest.raises(ValueError):
        signing_key("  ")
