"""A QGroundControl-style connection to a real-time ``refswarm sitl`` (raw pymavlink over UDP).

QGC's start-up sequence, with its own timeouts used as the client's waits (a reply that does
not come within one of them makes QGC retry; the test retries as QGC does, never asserts
an elapsed time): heartbeat, AUTOPILOT_VERSION (REQUEST_MESSAGE), the full parameter list
(PARAM_REQUEST_LIST, with PARAM_REQUEST_READ for any index missing), the mission list
(MISSION_REQUEST_LIST), then a plan upload and the new list.
"""

from __future__ import annotations

import math
import socket
import time

from udp_helpers import free_udp_port

from refswarm.comms.mavlink.parameters import PARAMETERS
from refswarm.comms.mavlink.protocol import DatagramParser, mavlink, new_mav, pack

M = mavlink
QGC_COMMAND_TIMEOUT = 3.0  # QGC's MAV_CMD ack timeout before a retry [s]
QGC_PARAM_TIMEOUT = 3.0  # no PARAM_VALUE for this long: QGC re-requests what is missing
QGC_MISSION_TIMEOUT = 1.5  # QGC's mission-protocol ack timeout [s]
QGC_RETRIES = 3


class Gcs:
    """System 255, component 190 (QGC's ids), on its own UDP port."""

    def __init__(self, port: int) -> None:
        self.mav, self.sink = new_mav(255, 190)
        self.parser = DatagramParser(new_mav(255, 190)[0])
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.vehicle = None

    def send(self, msg) -> None:
        self.sock.sendto(pack(self.mav, self.sink, msg), self.vehicle)

    def collect(self, seconds: float, until=None) -> list:
        out = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data, addr = self.sock.recvfrom(4096)
            except TimeoutError:
                continue
            self.vehicle = self.vehicle or addr
            msgs = self.parser.parse(data)
            out.extend(msgs)
            if until is not None and until(out):
                break
        return out

    def request(self, msg, until, timeout: float) -> list:
        """Send ``msg``; wait ``timeout`` for ``until(received)``; retry as QGC does."""
        got = []
        for _ in range(QGC_RETRIES):
            self.send(msg)
            prev = list(got)
            got += self.collect(timeout, until=lambda ms, prev=prev: until(prev + ms))
            if until(got):
                return got
        raise AssertionError(f"no reply to {msg.get_type()} after {QGC_RETRIES} tries")


def test_qgc_style_handshake_parameters_and_missions(sitl_factory):
    port = free_udp_port()
    sitl = sitl_factory(
        ["--bind", "127.0.0.1:0", "--api-port", "0", "--gcs-port", str(port), "--duration", "60"]
    )  # fmt: skip
    gcs = Gcs(port)
    try:
        hb = gcs.collect(5.0, until=lambda ms: any(m.get_type() == "HEARTBEAT" for m in ms))
        beat = next(m for m in hb if m.get_type() == "HEARTBEAT")
        assert beat.autopilot == M.MAV_AUTOPILOT_PX4 and beat.type == M.MAV_TYPE_QUADROTOR
        got = gcs.request(
            gcs.mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                        M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0),
            lambda ms: any(m.get_type() == "AUTOPILOT_VERSION" for m in ms),
            QGC_COMMAND_TIMEOUT,
        )  # fmt: skip
        caps = next(m for m in got if m.get_type() == "AUTOPILOT_VERSION").capabilities
        for bit in (
            "MISSION_INT",
            "COMMAND_INT",
            "PARAM_ENCODE_BYTEWISE",
            "MAVLINK2",
            "SET_POSITION_TARGET_LOCAL_NED",
            "SET_POSITION_TARGET_GLOBAL_INT",
        ):
            assert caps & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
        assert not caps & M.MAV_PROTOCOL_CAPABILITY_FTP  # not implemented, not claimed
        # the full parameter list: every index 0..count-1 once (missing ones read by index)
        values: dict[int, object] = {}

        def params_done(ms):
            for m in ms:
                if m.get_type() == "PARAM_VALUE":
                    values[m.param_index] = m
            return values and len(values) == next(iter(values.values())).param_count

        gcs.request(gcs.mav.param_request_list_encode(1, 1), params_done, QGC_PARAM_TIMEOUT)
        count = len(PARAMETERS)
        assert sorted(values) == list(range(count))
        assert {m.param_id for m in values.values()} == {s.name for s in PARAMETERS}
        # the mission list: empty at first
        got = gcs.request(gcs.mav.mission_request_list_encode(1, 1, 0),
                          lambda ms: any(m.get_type() == "MISSION_COUNT" for m in ms),
                          QGC_MISSION_TIMEOUT)  # fmt: skip
        assert next(m for m in got if m.get_type() == "MISSION_COUNT").count == 0
        # a two-item plan upload as QGC sends it
        items = [
            gcs.mav.mission_item_int_encode(1, 1, 0, 6, 22, 0, 1, 0, 0, 0, math.nan,
                                            473977420, 85455940, 5.0, 0),
            gcs.mav.mission_item_int_encode(1, 1, 1, 6, 16, 0, 1, 0, 0, 0, math.nan,
                                            473978000, 85455940, 5.0, 0),
        ]  # fmt: skip
        msg = gcs.mav.mission_count_encode(1, 1, 2, 0)
        for _ in range(3):
            got = gcs.request(msg, lambda ms: any(m.get_type() in ("MISSION_REQUEST_INT",
                              "MISSION_ACK") for m in ms), QGC_MISSION_TIMEOUT)  # fmt: skip
            last = [m for m in got if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK")][-1]
            if last.get_type() == "MISSION_ACK":
                break
            msg = items[last.seq]
        assert last.get_type() == "MISSION_ACK" and last.type == M.MAV_MISSION_ACCEPTED
        got = gcs.request(gcs.mav.mission_request_list_encode(1, 1, 0),
                          lambda ms: any(m.get_type() == "MISSION_COUNT" for m in ms),
                          QGC_MISSION_TIMEOUT)  # fmt: skip
        assert next(m for m in got if m.get_type() == "MISSION_COUNT").count == 2
    finally:
        gcs.sock.close()
    assert sitl.stop() == 0 and "Traceback" not in sitl.stderr
