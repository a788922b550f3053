"""Setpoint streamer: team references streamed to external MAVLink autopilots (issue 6, item 3).

Each :class:`SetpointLink` drives one vehicle (a PX4 or ArduPilot SITL instance, a real flight
controller, or a refswarm vehicle run as a MAVLink vehicle) with
``SET_POSITION_TARGET_LOCAL_NED`` (frame LOCAL_NED, default type mask 2048: position,
velocity, acceleration and yaw; 3072 is the same without yaw) sampled from its reference, plus its own HEARTBEAT at 1 Hz.
:class:`SetpointStreamer` paces all links on one absolute schedule (tick ``k`` at
``t0 + k / rate``, so the rate does not drift) and handles the replies between ticks.

Activation sequences (checked with COMMAND_ACKs, retried on timeout or rejection):

- ``autopilot="px4"``: stream for ``prestream`` (> 1 s, default 1.2 s), then
  ``MAV_CMD_DO_SET_MODE`` (base mode CUSTOM_MODE_ENABLED, main mode 6 = OFFBOARD), then
  ``MAV_CMD_COMPONENT_ARM_DISARM`` (arm), as PX4's offboard documentation requires;
- ``autopilot="ardupilot"``: stream, then DO_SET_MODE with ArduCopter's GUIDED (custom mode
  4), arm, and, if ``takeoff_altitude`` is given, ``MAV_CMD_NAV_TAKEOFF`` (ArduCopter needs a
  takeoff in GUIDED before it follows position targets).  ArduPilot keeps position targets
  but drops velocity/acceleration targets after GUID_TIMEOUT (3 s): the stream covers both.

URLs: ``udpin:HOST:PORT`` listens where the autopilot sends (a PX4 SITL instance i sends to
14540 + i - 1) and answers from there; ``udpout:HOST:PORT`` sends to the autopilot's port.
"""

from __future__ import annotations

import math
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from refswarm.comms.mavlink.endpoint import Target
from refswarm.comms.mavlink.protocol import (
    ARDUCOPTER_GUIDED,
    MASK_POSITION_VELOCITY_ACCELERATION_YAW,
    PX4_MAIN_OFFBOARD,
    DatagramParser,
    TlogWriter,
    enable_signing,
    mavlink,
    new_mav,
    pack,
    parse_udp_url,
    px4_mode_parts,
)

MIN_RATE_HZ = 20.0
MAX_RATE_HZ = 500.0

Reference = Callable[[float], Target]


@dataclass
class LinkStatus:
    """Progress of one link: phase, counters, what the vehicle's heartbeats say."""

    phase: str = "waiting"  # waiting -> streaming -> mode -> arm -> takeoff -> active | failed
    setpoints_sent: int = 0
    heartbeats_sent: int = 0
    vehicle_heartbeats: int = 0
    vehicle_custom_mode: int | None = None
    vehicle_armed: bool | None = None
    acks: list[tuple[int, int]] = field(default_factory=list)  # (command, result)
    failure: str = ""
    active_since: float | None = None

    @property
    def vehicle_in_offboard(self) -> bool:
        return self.vehicle_custom_mode is not None and (
            px4_mode_parts(self.vehicle_custom_mode)[0] == PX4_MAIN_OFFBOARD
        )


class SetpointLink:
    """One vehicle's stream and activation state machine (module docstring).

    Parameters
    ----------
    url : str
        ``udpin:HOST:PORT`` or ``udpout:HOST:PORT``.
    target_system : int
        The vehicle's system id.
    reference : callable
        ``reference(t) -> Target`` with ``t`` the seconds since the streamer started.
    autopilot : {"px4", "ardupilot"}
    activate : bool
        Run the activation sequence (False: only stream).
    type_mask : int
        Type mask of the setpoints (2048 = position+velocity+acceleration+yaw by default).
    signing_key : bytes, optional
        Sign everything sent (MAVLink 2 signing).
    """

    def __init__(
        self,
        url: str,
        target_system: int,
        reference: Reference,
        *,
        autopilot: str = "px4",
        activate: bool = True,
        type_mask: int = MASK_POSITION_VELOCITY_ACCELERATION_YAW,
        prestream: float = 1.2,
        ack_timeout: float = 1.0,
        retries: int = 5,
        takeoff_altitude: float | None = None,
        source_system: int = 200,
        source_component: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER,
        signing_key: bytes | None = None,
        tlog=None,
    ) -> None:
        if autopilot not in ("px4", "ardupilot"):
            raise ValueError(f"autopilot must be 'px4' or 'ardupilot', got {autopilot!r}")
        if not 1 <= int(target_system) <= 250:
            raise ValueError("target system id must be in 1..250")
        if prestream <= 1.0 and activate and autopilot == "px4":
            raise ValueError("PX4 wants the stream flowing for more than 1 s before OFFBOARD")
        self.url = parse_udp_url(url)
        self.target_system = int(target_system)
        self.reference = reference
        self.autopilot = autopilot
        self.activate = activate
        self.type_mask = int(type_mask)
        self.prestream = float(prestream)
        self.ack_timeout = float(ack_timeout)
        self.retries = int(retries)
        self.takeoff_altitude = takeoff_altitude
        self.mav, self._sink = new_mav(source_system, source_component)
        if signing_key is not None:
            enable_signing(self.mav, signing_key, link_id=self.target_system)
        self.parser = DatagramParser(self.mav)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if self.url.mode == "udpin":
            self.sock.bind((self.url.host, self.url.port))
            self.peer: tuple[str, int] | None = None
        else:
            self.sock.bind(("0.0.0.0" if self.url.host != "127.0.0.1" else "127.0.0.1", 0))
            self.peer = (self.url.host, self.url.port)
        self.sock.setblocking(False)
        self.tlog = TlogWriter(tlog) if tlog is not None else None
        self.status = LinkStatus(phase="waiting" if self.peer is None else "streaming")
        self._stream_start: float | None = None
        self._pending: tuple[int, float, int] | None = None  # (command, sent at, tries)
        self._next_hb = -math.inf
        self._retry_at = -math.inf

    # ------------------------------------------------------------------ sending
    def _send(self, msg) -> None:
        if self.peer is None:
            return
        buf = pack(self.mav, self._sink, msg)
        if self.tlog is not None:
            self.tlog.write(buf)
        try:
            self.sock.sendto(buf, self.peer)
        except OSError:
            pass

    def _command(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self._send(self.mav.command_long_encode(self.target_system, 1, command, 0, *p))

    def tick(self, now: float, t: float) -> None:
        """Send this tick's setpoint (and a heartbeat when due), advance the activation."""
        if self.peer is None:
            return
        if self._stream_start is None:
            self._stream_start = now
            if self.status.phase == "waiting":
                self.status.phase = "streaming"
        if now >= self._next_hb:
            self._next_hb = now + 1.0
            self._send(
                self.mav.heartbeat_encode(
                    mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                    mavlink.MAV_STATE_ACTIVE,
                )
            )  # fmt: skip
            self.status.heartbeats_sent += 1
        ref = self.reference(t)
        self._send(
            self.mav.set_position_target_local_ned_encode(
                int(t * 1000) & 0xFFFFFFFF, self.target_system, 1, mavlink.MAV_FRAME_LOCAL_NED,
                self.type_mask, *ref.position, *ref.velocity, *ref.acceleration, ref.yaw, 0.0,
            )
        )  # fmt: skip
        self.status.setpoints_sent += 1
        if self.activate:
            self._advance(now)

    def _advance(self, now: float) -> None:
        st = self.status
        if st.phase == "streaming" and now - self._stream_start >= self.prestream:
            self._start_step("mode", now)
        elif self._pending is not None and now >= self._retry_at:
            command, _sent, tries = self._pending
            if tries >= self.retries:
                st.phase = "failed"
                st.failure = f"no accepted COMMAND_ACK for command {command} after {tries} tries"
                self._pending = None
                return
            self._issue(command, now, tries + 1)

    def _start_step(self, phase: str, now: float) -> None:
        self.status.phase = phase
        command = {
            "mode": mavlink.MAV_CMD_DO_SET_MODE,
            "arm": mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
            "takeoff": mavlink.MAV_CMD_NAV_TAKEOFF,
        }[phase]
        self._issue(command, now, 1)

    def _issue(self, command: int, now: float, tries: int) -> None:
        M = mavlink
        if command == M.MAV_CMD_DO_SET_MODE:
            main = PX4_MAIN_OFFBOARD if self.autopilot == "px4" else ARDUCOPTER_GUIDED
            self._command(command, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, 0)
        elif command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            self._command(command, 1.0)
        else:
            self._command(command, 0, 0, 0, math.nan, math.nan, math.nan, self.takeoff_altitude)
        self._pending = (command, now, tries)
        self._retry_at = now + self.ack_timeout

    # ------------------------------------------------------------------ receiving
    def receive(self, now: float) -> None:
        """Handle every pending datagram (each parsed on its own)."""
        for _ in range(256):
            try:
                data, addr = self.sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                continue
            for msg in self.parser.parse(data):
                if msg.get_srcSystem() != self.target_system:
                    continue
                if self.tlog is not None:
                    self.tlog.write(bytes(msg.get_msgbuf()))
                if self.peer is None:
                    self.peer = addr
                self._on_message(msg, now)

    def _on_message(self, msg, now: float) -> None:
        st = self.status
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            st.vehicle_heartbeats += 1
            st.vehicle_custom_mode = int(msg.custom_mode)
            st.vehicle_armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "COMMAND_ACK" and self._pending is not None:
            command = self._pending[0]
            if msg.command != command:
                return
            st.acks.append((int(msg.command), int(msg.result)))
            if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
                return
            if msg.result != mavlink.MAV_RESULT_ACCEPTED:
                self._retry_at = now + 0.5  # retry after a short pause
                return
            self._pending = None
            if st.phase == "mode":
                self._start_step("arm", now)
            elif st.phase == "arm" and self.autopilot == "ardupilot" and self.takeoff_altitude:
                self._start_step("takeoff", now)
            else:
                st.phase = "active"
                st.active_since = now

    def close(self) -> None:
        try:
            self.sock.close()
        finally:
            if self.tlog is not None:
                self.tlog.close()


@dataclass
class StreamReport:
    """Ticks run, achieved tick rate, worst tick lateness and the links' status."""

    ticks: int
    duration: float
    rate_hz: float
    max_late_s: float
    links: list[LinkStatus]


class SetpointStreamer:
    """Streams every link at ``rate_hz`` (default 50 Hz, never below 20 Hz) on one schedule."""

    def __init__(self, links: list[SetpointLink], rate_hz: float = 50.0) -> None:
        if not MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ:
            raise ValueError(
                f"setpoint rate must be in [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}] Hz, got {rate_hz:g}"
            )
        if not links:
            raise ValueError("no links to stream to")
        self.links = links
        self.rate_hz = float(rate_hz)

    def run(
        self, duration: float | None = None, should_stop: Callable[[], bool] = lambda: False
    ) -> StreamReport:
        """Stream until ``duration`` seconds have passed or ``should_stop()``."""
        period = 1.0 / self.rate_hz
        socks = {link.sock.fileno(): link for link in self.links}
        t0 = time.monotonic()
        k = 0
        max_late = 0.0
        while not should_stop():
            due = t0 + k * period
            if duration is not None and k * period >= duration:
                break
            now = time.monotonic()
            max_late = max(max_late, now - due)
            if now - due > 0.5:  # suspended or starved: restart the schedule
                t0 = now - k * period
            for link in self.links:
                link.tick(now, now - t0)
            k += 1
            deadline = t0 + k * period
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0 or should_stop():
                    break
                try:
                    ready, _, _ = select.select(list(socks), [], [], remaining)
                except InterruptedError:
                    continue
                now = time.monotonic()
                for fd in ready:
                    socks[fd].receive(now)
        return StreamReport(
            k, time.monotonic() - t0, k / max(time.monotonic() - t0, 1e-9), max_late,
            [link.status for link in self.links],
        )  # fmt: skip

    def close(self) -> None:
        for link in self.links:
            link.close()
