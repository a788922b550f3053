"""A PX4-SITL-style MAVLink vehicle endpoint over UDP: the place that wires the microservices.

The endpoint does not own the simulation.  A vehicle loop owns the plant and the controller
and, at every control step, calls::

    target = endpoint.service(now, state, reference)

with the wall-clock (or simulated) time ``now`` [s, monotonic], the vehicle's measured
:class:`VehicleState` and the team ``reference`` (:class:`Target`) it would follow in MISSION
mode.  ``service`` reads every pending datagram (each parsed on its own), hands each whitelisted
message to its microservice, sends what is due and returns the :class:`Target` the controller
must track now.  :attr:`VehicleEndpoint.armed` tells the loop whether the motors run.

The microservices, each a socket-free state machine in its own module:

- :mod:`~refswarm.comms.mavlink.parameters`: PARAM_* (a PX4-named parameter set bound to the
  behaviour, persisted to ``EndpointConfig.params_path``);
- :mod:`~refswarm.comms.mavlink.missions`: MISSION_* upload / download / clear / set current;
- :mod:`~refswarm.comms.mavlink.commands`: COMMAND_LONG and COMMAND_INT, each acknowledged;
- :mod:`~refswarm.comms.mavlink.navigator`: the flight modes, mission execution, landed state;
- :mod:`~refswarm.comms.mavlink.offboard`: SET_POSITION_TARGET_* / SET_ATTITUDE_TARGET;
- :mod:`~refswarm.comms.mavlink.telemetry`: streams, their intervals, STATUSTEXT.

Wire behaviour (PX4 SITL instance ``i``): system id ``i``, component 1 (autopilot); one UDP
socket bound to ``bind`` (PX4 uses 14580 + i - 1), telemetry to the developer-API port
14540 + i - 1 and the ground-station port 14550 on 127.0.0.1 and to every peer that sent a valid
message; replies go to the sender.  Messages addressed to another system or component are
ignored.  TIMESYNC requests and PING are answered.

Offboard semantics (PX4): switching to OFFBOARD is refused unless a setpoint arrived within
``stream_max_age`` (0.5 s); in OFFBOARD a stream silent for ``COM_OF_LOSS_T`` triggers the
``COM_OBL_RC_ACT`` failsafe (Hold by default: this vehicle has no RC).

Robustness: only the message types in :data:`WHITELIST` are acted on (others are counted in
``stats["ignored"]``); rejected setpoints are counted (``stats["rejected"]``) and reported once
per reason while they repeat; garbage is counted in ``stats["bad"]``; with a signing key every
message except HEARTBEAT must be signed (refused ones counted in ``stats["unsigned_refused"]``).
"""

from __future__ import annotations

import math
import select
import socket
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from refswarm.comms.mavlink.commands import CommandHandler, from_message
from refswarm.comms.mavlink.geodesy import EARTH_RADIUS, to_global
from refswarm.comms.mavlink.missions import MissionItem, MissionProtocol
from refswarm.comms.mavlink.navigator import Navigator, Target, VehicleState
from refswarm.comms.mavlink.offboard import (
    Envelope,
    OffboardTracker,
    parse_attitude,
    parse_global,
    parse_local,
)
from refswarm.comms.mavlink.parameters import ParameterService, ParameterTable
from refswarm.comms.mavlink.protocol import (
    PX4_AUTO_LAND,
    PX4_AUTO_LOITER,
    PX4_AUTO_MISSION,
    PX4_AUTO_RTL,
    PX4_AUTO_TAKEOFF,
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    PX4_MAIN_POSCTL,
    PX4_POSCTL_ORBIT,
    DatagramParser,
    TlogWriter,
    enable_signing,
    mavlink,
    new_mav,
    pack,
    px4_custom_mode,
)
from refswarm.comms.mavlink.telemetry import DEFAULT_RATES, StatusTexts, Streams, encode

__all__ = ["DEFAULT_RATES", "EARTH_RADIUS", "MODES", "WHITELIST", "EndpointConfig", "Envelope",
           "Target", "VehicleEndpoint", "VehicleState"]  # fmt: skip

M = mavlink

#: message types the endpoint acts on; every other valid message is counted and ignored
WHITELIST = frozenset(
    {
        "HEARTBEAT", "COMMAND_LONG", "COMMAND_INT", "SET_MODE",
        "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET",
        "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET",
        "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
        "MISSION_ACK", "TIMESYNC", "PING",
    }
)  # fmt: skip
_PARAM_MSGS = {"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"}

#: flight modes: name -> (PX4 main mode, sub mode)
MODES = {
    "mission": (PX4_MAIN_AUTO, PX4_AUTO_MISSION),
    "hold": (PX4_MAIN_AUTO, PX4_AUTO_LOITER),
    "takeoff": (PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF),
    "land": (PX4_MAIN_AUTO, PX4_AUTO_LAND),
    "rtl": (PX4_MAIN_AUTO, PX4_AUTO_RTL),
    "posctl": (PX4_MAIN_POSCTL, 0),  # no stick input here: holds like HOLD
    "orbit": (PX4_MAIN_POSCTL, PX4_POSCTL_ORBIT),
    "offboard": (PX4_MAIN_OFFBOARD, 0),
}
#: COM_OBL_RC_ACT -> the mode after an offboard loss (0-2 need RC, absent here: Hold)
_OBL_ACTIONS = {0: "hold", 1: "hold", 2: "hold", 3: "rtl", 4: "land", 5: "hold"}
_SO_TIMESTAMP = 29  # Linux SO_TIMESTAMP (SCM_TIMESTAMP): struct timeval of the arrival


def _kernel_time(ancdata) -> float:
    for level, kind, data in ancdata:
        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMP and len(data) >= 16:
            sec, usec = struct.unpack("qq", data[:16])
            return sec + usec * 1e-6
    return time.time()


def _default_destinations(system_id: int) -> tuple[tuple[str, int], ...]:
    return (("127.0.0.1", 14540 + system_id - 1), ("127.0.0.1", 14550))


@dataclass
class EndpointConfig:
    """Ports, identity and behaviour of one vehicle endpoint.

    ``bind`` is the local (host, port) of the endpoint's only socket; the default follows PX4
    SITL (14580 + i - 1), port 0 lets the system choose.  ``destinations`` default to the
    developer-API port 14540 + i - 1 and the ground-station port 14550 on 127.0.0.1.  ``home``
    is (latitude [deg], longitude [deg], altitude AMSL [m]) of the local origin.
    ``signing_key`` (32 bytes) turns MAVLink 2 signing on; ``tlog`` is the path of the traffic
    log.  ``record_arrivals`` keeps the kernel receive time of every accepted setpoint in
    :attr:`VehicleEndpoint.arrivals`.  ``team_reference`` says the reference given to
    ``service`` is a real mission (MISSION mode flies it when nothing was uploaded; without
    it MISSION mode needs an uploaded mission).  ``params`` presets parameter values (a
    ``.params`` file's, ``COM_OF_LOSS_T`` from ``offboard_loss_timeout``); ``params_path`` is
    where every change is saved; ``mission`` is a mission loaded from a plan file.
    ``team_master`` makes this the Master of a team run: a mission uploaded here is flown by
    the whole team (:attr:`VehicleEndpoint.team_requests`, docs/mavlink.md).
    """

    system_id: int = 1
    component_id: int = 1
    bind: tuple[str, int] | None = None
    destinations: tuple[tuple[str, int], ...] | None = None
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)
    offboard_loss_timeout: float = 1.0
    stream_max_age: float = 0.5
    envelope: Envelope = field(default_factory=Envelope)
    rates: dict[str, float] = field(default_factory=dict)
    signing_key: bytes | None = None
    tlog: Path | None = None
    armed: bool = True
    mode: str = "mission"
    hover_thrust: float = 0.5
    statustext_per_s: float = 5.0
    record_arrivals: bool = False
    team_reference: bool = True
    params: dict[str, float] = field(default_factory=dict)
    params_path: Path | None = None
    mission: list[MissionItem] = field(default_factory=list)
    team_master: bool = False

    def __post_init__(self) -> None:
        if not 1 <= int(self.system_id) <= 250:
            raise ValueError(f"system id must be in 1..250, got {self.system_id}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {sorted(MODES)}, got {self.mode!r}")
        if self.bind is None:
            self.bind = ("127.0.0.1", 14580 + int(self.system_id) - 1)
        if self.destinations is None:
            self.destinations = _default_destinations(int(self.system_id))
        Streams(self.rates)  # validates the names
        if not self.offboard_loss_timeout > 0.0:
            raise ValueError("the offboard loss timeout must be positive")


class VehicleEndpoint:
    """One vehicle's MAVLink side (module docstring); drive it with :meth:`service`."""

    def __init__(self, config: EndpointConfig, g: float = 9.81) -> None:
        self.config = config
        self.g = float(g)
        self.sid = int(config.system_id)
        self.cid = int(config.component_id)
        self.home = tuple(config.home)
        self.mav, self._sink = new_mav(self.sid, self.cid)
        if config.signing_key is not None:
            enable_signing(self.mav, config.signing_key, link_id=self.sid,
                           accept_unsigned=(M.MAVLINK_MSG_ID_HEARTBEAT,))  # fmt: skip
        self.parser = DatagramParser(self.mav)
        # the microservices
        self.params = ParameterTable(self.sid)
        self.params.preset({"COM_OF_LOSS_T": config.offboard_loss_timeout}, "endpoint")
        self.params.preset(dict(config.params), "parameters")
        self.params.path = config.params_path
        if config.params_path is not None:
            self.params.save(config.params_path)
        self.param_service = ParameterService(self.params, self.mav, self.sid, self.cid,
                                              notify=self._statustext)  # fmt: skip
        self.missions = MissionProtocol(self.mav, self.sid, self.cid)
        self.nav = Navigator(self.params, self.home, config.team_reference, config.mode,
                             bool(config.armed))  # fmt: skip
        self.nav.team_mission = bool(config.team_master)
        self.team_requests: list[int] = []  # "fly the mission from item seq" (team Master)
        self.team_progress = None  # TeamProgress of the route the team flies
        self.team_centre = None  # the team's reference centre (team frame), set by the vehicle
        self.offboard = OffboardTracker(self._offboard_limits, self.g, config.hover_thrust,
                                        config.envelope.max_acceleration)  # fmt: skip
        self.nav.offboard_target = self._offboard_target
        self.streams = Streams(config.rates)
        self.texts = StatusTexts(config.statustext_per_s)
        self.commands = CommandHandler(self.nav, self.streams, self.missions, self.home,
                                       lambda: self.setpoint_age <= config.stream_max_age,
                                       self._enter_offboard)  # fmt: skip
        if config.mission:
            self.missions.store(list(config.mission))
        # the socket
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # room for a burst of datagrams while the vehicle is busy (capped by rmem_max)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        try:
            self.sock.bind(config.bind)
        except OSError as exc:
            self.sock.close()
            raise OSError(
                f"cannot bind MAVLink port {config.bind[0]}:{config.bind[1]}: {exc}"
            ) from exc
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.arrivals: list[float] = []
        self._arrival = 0.0
        self._kernel_ts = False
        if config.record_arrivals and sys.platform.startswith("linux"):
            self.sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMP, 1)
            self._kernel_ts = True
        self.tlog = TlogWriter(config.tlog) if config.tlog is not None else None
        self.destinations = [tuple(d) for d in config.destinations]
        self.peers: list[tuple[str, int]] = []
        self.stats = {
            "datagrams": 0, "messages": 0, "bad": 0, "ignored": 0, "rejected": 0,
            "setpoints": 0, "commands": 0, "unsigned_refused": 0, "params_set": 0,
            "mission_refused": 0, "team_routes": 0,
        }  # fmt: skip
        self._setpoint_time = -math.inf
        self._last_now: float | None = None
        self._state: VehicleState | None = None
        self._now = 0.0
        self.target: Target | None = None
        self.mode_log: list[tuple[float, str]] = []
        self.reached: list[int] = []

    # ------------------------------------------------------------------ public interface
    @property
    def armed(self) -> bool:
        return self.nav.armed

    @property
    def mode(self) -> str:
        return self.nav.mode

    @property
    def state(self) -> VehicleState:
        return self._state

    @property
    def custom_mode(self) -> int:
        main, sub = MODES[self.nav.mode]
        return px4_custom_mode(main, sub)

    @property
    def setpoint_age(self) -> float:
        """Seconds since the last accepted external setpoint (inf if none)."""
        return self._now - self._setpoint_time

    def service(self, now: float, state: VehicleState, reference: Target) -> Target:
        """One control step: receive and act, send what is due, return the active target."""
        dt = 0.0 if self._last_now is None else min(max(now - self._last_now, 0.0), 0.1)
        first = self._last_now is None
        self._last_now = now
        self._now = now
        self._state = state
        self.nav.state = state
        if first:
            self.nav.hold_here(self.nav.mode)
            self.offboard.reset(state.position, state.velocity, state.attitude)
            if self.missions.items:
                self.missions.changed = True
        self._receive()
        for msg, addr in self.missions.tick(now):
            self._send_to(msg, [addr])
        self._mission_to_navigator()
        if self.nav.mode == "offboard" and now - self._setpoint_time > self.params["COM_OF_LOSS_T"]:
            action = _OBL_ACTIONS.get(int(self.params["COM_OBL_RC_ACT"]), "hold")
            self._statustext("Offboard setpoints lost: failsafe " + action.upper(),
                             M.MAV_SEVERITY_WARNING, essential=True)  # fmt: skip
            {"hold": self.nav.hold_here, "rtl": self.nav.rtl, "land": self.nav.land}[action]()
        target = self.nav.update(dt, now, state, reference)
        if self.team_progress is not None and self.team_centre is not None:
            self.team_progress.update(self.team_centre, now)
        self.target = target
        self._events()
        for msg, addr in self.param_service.pending():
            self._send_to(msg, [addr])
        self._send_telemetry(now)
        return target

    def take_team_request(self) -> int | None:
        """The item the team's mission is to start from (the latest request), or None."""
        if not self.team_requests:
            return None
        seq = self.team_requests[-1]
        self.team_requests.clear()
        return seq

    def team_refused(self, why: str) -> None:
        """A team mission that could not be flown: said once, the mission left as uploaded."""
        self.stats["mission_refused"] += 1
        self._statustext(why, M.MAV_SEVERITY_WARNING, essential=True)

    def poll(self, now: float) -> None:
        """Handle pending datagrams at time ``now`` (same clock as :meth:`service`), with the
        state given to the last :meth:`service`."""
        if self._state is not None:
            self._now = max(self._now, now)
            self._receive()
            for msg, addr in self.param_service.pending():
                self._send_to(msg, [addr])

    def wait(self, timeout: float) -> bool:
        """Block up to ``timeout`` seconds until a datagram is readable (True) or not."""
        if timeout <= 0.0:
            return False
        try:
            ready, _, _ = select.select([self.sock], [], [], timeout)
        except (OSError, ValueError):
            return False
        return bool(ready)

    def close(self) -> None:
        """Close the socket and the log (idempotent)."""
        try:
            self.sock.close()
        finally:
            if self.tlog is not None:
                self.tlog.close()

    def __enter__(self) -> VehicleEndpoint:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def geodetic(self, position) -> tuple[float, float, float]:
        """(lat [deg], lon [deg], alt AMSL [m]) of a NED position, flat earth about home."""
        return to_global(self.home, position)

    # ------------------------------------------------------------------ receiving
    def _receive(self, budget: int = 256) -> None:
        for _ in range(budget):
            try:
                if self._kernel_ts:
                    data, anc, _flags, addr = self.sock.recvmsg(4096, 64)
                    self._arrival = _kernel_time(anc)
                else:
                    data, addr = self.sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable surfacing on Linux: ignore
                continue
            self.stats["datagrams"] += 1
            refused0 = self.mav.signing.reject_count
            bad0 = self.parser.bad
            msgs = self.parser.parse(data)
            self.stats["bad"] += self.parser.bad - bad0
            self.stats["unsigned_refused"] += self.mav.signing.reject_count - refused0
            for msg in msgs:
                self.stats["messages"] += 1
                if self.tlog is not None:
                    self.tlog.write(bytes(msg.get_msgbuf()))
                kind = msg.get_type()
                if kind not in WHITELIST:
                    self.stats["ignored"] += 1
                    continue
                if addr not in self.peers and addr not in self.destinations:
                    self.peers.append(addr)
                    del self.peers[:-8]
                try:
                    self._handle(kind, msg, addr)
                except Exception:  # noqa: BLE001 - a message must never stop the vehicle
                    self.stats["bad"] += 1

    def _for_me(self, msg) -> bool:
        comp = getattr(msg, "target_component", 0)
        return msg.target_system in (0, self.sid) and comp in (0, self.cid)

    def _handle(self, kind: str, msg, addr) -> None:
        if kind == "HEARTBEAT":
            return
        if kind == "TIMESYNC":
            if msg.tc1 == 0:
                self._send_to(self.mav.timesync_encode(time.time_ns(), msg.ts1), [addr])
            return
        if kind == "PING":
            if msg.target_system == 0 and msg.target_component == 0:
                reply = self.mav.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                             msg.get_srcComponent())  # fmt: skip
                self._send_to(reply, [addr])
            return
        if not self._for_me(msg):
            return
        if kind in _PARAM_MSGS:
            before = dict(self.params.values)
            for reply, to_sender in self.param_service.handle(msg, addr):
                self._send_to(reply, [addr]) if to_sender else self._broadcast(reply, addr)
            self.stats["params_set"] += before != self.params.values
            return
        if kind.startswith("MISSION_"):
            refused0 = self.missions.refused
            for reply, to in self.missions.handle(msg, addr, self._now):
                self._send_to(reply, [to])
            self.stats["mission_refused"] += self.missions.refused - refused0
            self._mission_to_navigator()  # at once: a mode switch may follow in this poll
            return
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            st = self._state
            self._on_setpoint(parse_local(msg, self.config.envelope, st.position, st.attitude[2]))
            return
        if kind == "SET_POSITION_TARGET_GLOBAL_INT":
            self._on_setpoint(parse_global(msg, self.config.envelope, self.home))
            return
        if kind == "SET_ATTITUDE_TARGET":
            self._on_setpoint(parse_attitude(msg, self.config.envelope, self.config.hover_thrust))
            return
        if kind == "SET_MODE":
            main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
            self.commands.set_mode(main, sub)
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self.stats["commands"] += 1
            cmd = from_message(msg)
            result, replies = self.commands.execute(cmd)
            ack = self.mav.command_ack_encode(
                cmd.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
            self._send_to(ack, [addr])
            for name in replies:
                if name.startswith("MESSAGE_INTERVAL:"):
                    mid = int(name.split(":")[1])
                    reply = self.mav.message_interval_encode(mid, self.streams.interval_us(mid))
                    self._send_to(reply, [addr])
                else:
                    self._send_to(encode(name, self), [addr])

    def _mission_to_navigator(self) -> None:
        if self.missions.changed:
            self.missions.changed = False
            self.nav.set_mission(self.missions.items, self.missions.current)

    # ------------------------------------------------------------------ setpoints
    def _offboard_limits(self) -> tuple[float, float, float, float, float]:
        p = self.params
        return (p["MPC_XY_VEL_MAX"], p["MPC_Z_VEL_MAX_UP"], p["MPC_Z_VEL_MAX_DN"],
                p["MPC_ACC_HOR"], p["MPC_ACC_UP_MAX"])  # fmt: skip

    def _on_setpoint(self, result) -> None:
        if isinstance(result, str):
            self.stats["rejected"] += 1
            self._statustext(f"Setpoint rejected: {result}", M.MAV_SEVERITY_WARNING)
            return
        self.stats["setpoints"] += 1
        self.offboard.accept(result, self.nav.mode == "offboard", self._state)
        self._setpoint_time = self._now
        if self._kernel_ts:
            self.arrivals.append(self._arrival)

    def _enter_offboard(self) -> None:
        st = self._state
        self.offboard.reset(st.position, st.velocity, st.attitude)

    def _offboard_target(self, dt: float) -> Target | None:
        if self.offboard.setpoint is None:
            return None
        pos, vel, acc, yaw = self.offboard.target(dt, self._state.position)
        return Target(pos, vel, acc, yaw, "offboard")

    # ------------------------------------------------------------------ sending
    def _events(self) -> None:
        events, self.nav.events = self.nav.events, []
        for ev in events:
            if ev[0] == "text":
                self._statustext(ev[1], ev[2], essential=True)
            elif ev[0] == "mode":
                self.mode_log.append((self._now, ev[1]))
                self.streams.send_now("HEARTBEAT", self._now)
                self._statustext(f"Mode {ev[1].upper()}", M.MAV_SEVERITY_INFO, essential=True)
            elif ev[0] == "reached":
                self.reached.append(ev[1])
                self._broadcast(self.mav.mission_item_reached_encode(ev[1]))
                self.streams.send_now("MISSION_CURRENT", self._now)
            elif ev[0] == "current":
                self.missions.current = ev[1]
                self.streams.send_now("MISSION_CURRENT", self._now)
            elif ev[0] == "armed":
                self.streams.send_now("HEARTBEAT", self._now)
            elif ev[0] == "team_start":
                self.team_requests.append(ev[1])

    def _send_to(self, msg, addrs) -> None:
        buf = pack(self.mav, self._sink, msg)
        if self.tlog is not None:
            self.tlog.write(buf)
        for addr in addrs:
            try:
                self.sock.sendto(buf, addr)
            except OSError:
                pass

    def _broadcast(self, msg, also=None) -> None:
        addrs = self.destinations + self.peers
        if also is not None and also not in addrs:
            addrs = [*addrs, also]
        self._send_to(msg, addrs)

    def _statustext(self, text: str, severity: int, essential: bool = False) -> None:
        self.texts.post(text, severity, self._now, essential)

    def _send_telemetry(self, now: float) -> None:
        for severity, text in self.texts.take(now):
            self._broadcast(
                self.mav.statustext_encode(severity, text.encode("ascii", "replace")[:50])
            )
        for name in self.streams.due(now):
            self._broadcast(encode(name, self))
