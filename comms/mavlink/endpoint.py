"""A PX4-SITL-style MAVLink vehicle endpoint over UDP (issue 6, items 1, 2, 4 and 5).

The endpoint does not own the simulation.  A vehicle loop owns the plant and the controller
and, at every control step, calls::

    target = endpoint.service(now, state, reference)

with the wall-clock (or simulated) time ``now`` [s, monotonic], the vehicle's measured
:class:`VehicleState` and the team ``reference`` (:class:`Target`) it would follow on its own.
``service`` reads every pending datagram (each parsed on its own), acts on the whitelisted
messages, sends the telemetry that is due and returns the :class:`Target` the controller must
track now: the team reference outside OFFBOARD, the external setpoint in OFFBOARD, the hold
point in HOLD, a climb or descent in TAKEOFF / LAND.  :attr:`VehicleEndpoint.armed` tells the
loop whether the motors run: a disarmed vehicle sits on the ground and the loop does not
advance its plant.  Between steps the loop may block in :meth:`VehicleEndpoint.wait` instead
of sleeping, so that it wakes when a datagram arrives.

Wire behaviour (PX4 SITL instance ``i``):

- system id ``i``, component 1 (autopilot); one UDP socket bound to ``bind`` (PX4 uses
  14580 + i - 1), telemetry to the developer-API port 14540 + i - 1 and the ground-station port
  14550 on 127.0.0.1, and to every peer that sent a valid message; replies (COMMAND_ACK,
  requested messages) go to the sender;
- HEARTBEAT 1 Hz (``MAV_TYPE_QUADROTOR``, ``MAV_AUTOPILOT_PX4``, base mode with
  ``CUSTOM_MODE_ENABLED`` and ``SAFETY_ARMED``, PX4 custom mode), SYS_STATUS 1 Hz,
  EXTENDED_SYS_STATE 2 Hz, ATTITUDE 20 Hz, LOCAL_POSITION_NED 20 Hz, GLOBAL_POSITION_INT
  10 Hz (flat-earth offset from the home latitude/longitude), POSITION_TARGET_LOCAL_NED 10 Hz
  (the target being tracked), HOME_POSITION 0.5 Hz; AUTOPILOT_VERSION and any of these on
  ``MAV_CMD_REQUEST_MESSAGE``; rates changed by ``MAV_CMD_SET_MESSAGE_INTERVAL``;
- COMMAND_LONG 400 (arm/disarm), 22 (takeoff), 21 (land), 176 (DO_SET_MODE), 512
  (REQUEST_MESSAGE), 511 (SET_MESSAGE_INTERVAL), 520 (legacy capability request) acknowledged
  with COMMAND_ACK to the sender; other commands get ``MAV_RESULT_UNSUPPORTED``;
- SET_POSITION_TARGET_LOCAL_NED (frame LOCAL_NED, any per-axis combination of position,
  velocity and acceleration, yaw or yaw rate) and SET_ATTITUDE_TARGET (attitude + thrust, flown
  as the acceleration they command); SET_MODE as DO_SET_MODE.

Offboard semantics (PX4): switching to OFFBOARD is refused unless a setpoint arrived within
``stream_max_age`` (0.5 s: PX4 wants the stream at 2 Hz or more before the switch); in OFFBOARD
a stream silent for ``offboard_loss_timeout`` (1 s, PX4's ``COM_OF_LOSS_T``) makes the vehicle
hold its position (AUTO.LOITER), with a STATUSTEXT and the new mode in the next HEARTBEAT
(sent at once).  Outside OFFBOARD setpoints are stored but not flown.

Robustness: only the message types in :data:`WHITELIST` are acted on (others are counted in
``stats["ignored"]``); setpoints with NaN/inf in a used field or outside the
:class:`Envelope` are rejected with a STATUSTEXT and counted (``stats["rejected"]``);
garbage is counted in ``stats["bad"]``; with a signing key every message except HEARTBEAT must
be signed (refused ones counted in ``stats["unsigned_refused"]``).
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

from refswarm.comms.mavlink.protocol import (
    ATT_IGNORE_ATTITUDE,
    ATT_IGNORE_PITCH_RATE,
    ATT_IGNORE_ROLL_RATE,
    ATT_IGNORE_THRUST,
    ATT_IGNORE_YAW_RATE,
    FORCE_SETPOINT,
    IGNORE_YAW,
    IGNORE_YAW_RATE,
    PX4_AUTO_LAND,
    PX4_AUTO_LOITER,
    PX4_AUTO_MISSION,
    PX4_AUTO_TAKEOFF,
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    PX4_MAIN_POSCTL,
    DatagramParser,
    TlogWriter,
    enable_signing,
    mavlink,
    new_mav,
    pack,
    px4_custom_mode,
)

Vec3 = tuple[float, float, float]

#: message types the endpoint acts on; every other valid message is counted and ignored
WHITELIST = frozenset(
    {
        "HEARTBEAT",
        "COMMAND_LONG",
        "SET_POSITION_TARGET_LOCAL_NED",
        "SET_ATTITUDE_TARGET",
        "SET_MODE",
    }
)

#: flight modes: name -> (PX4 main mode, sub mode)
MODES = {
    "mission": (PX4_MAIN_AUTO, PX4_AUTO_MISSION),  # following the team reference
    "hold": (PX4_MAIN_AUTO, PX4_AUTO_LOITER),
    "takeoff": (PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF),
    "land": (PX4_MAIN_AUTO, PX4_AUTO_LAND),
    "posctl": (PX4_MAIN_POSCTL, 0),  # no stick input here: holds like HOLD
    "offboard": (PX4_MAIN_OFFBOARD, 0),
}

EARTH_RADIUS = 6_378_137.0  # WGS-84 equatorial radius [m], flat-earth offsets

# default telemetry rates [Hz]
DEFAULT_RATES = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 2.0,
    "ATTITUDE": 20.0,
    "LOCAL_POSITION_NED": 20.0,
    "GLOBAL_POSITION_INT": 10.0,
    "POSITION_TARGET_LOCAL_NED": 10.0,
    "HOME_POSITION": 0.5,
}
_MSG_IDS = {
    "HEARTBEAT": mavlink.MAVLINK_MSG_ID_HEARTBEAT,
    "SYS_STATUS": mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    "EXTENDED_SYS_STATE": mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "ATTITUDE": mavlink.MAVLINK_MSG_ID_ATTITUDE,
    "LOCAL_POSITION_NED": mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "GLOBAL_POSITION_INT": mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "POSITION_TARGET_LOCAL_NED": mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    "HOME_POSITION": mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    "AUTOPILOT_VERSION": mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
}
_NAMES_BY_ID = {v: k for k, v in _MSG_IDS.items()}

_SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)
_CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
)  # COMMAND_INT, missions, parameters and FTP are not claimed: they are not handled
_FORCE_DISARM = 21196.0
_REQUIRED_PARAMS = {  # parameters that must be finite (clients send NaN in unused ones)
    mavlink.MAV_CMD_DO_SET_MODE: (1, 2),
    mavlink.MAV_CMD_REQUEST_MESSAGE: (1,),
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: (1, 2),
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: (1,),
}
_SO_TIMESTAMP = 29  # Linux SO_TIMESTAMP (SCM_TIMESTAMP): struct timeval of the arrival


def _kernel_time(ancdata) -> float:
    for level, kind, data in ancdata:
        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMP and len(data) >= 16:
            sec, usec = struct.unpack("qq", data[:16])
            return sec + usec * 1e-6
    return time.time()  # PX4/ArduPilot magic param2 of a forced disarm


@dataclass(frozen=True)
class VehicleState:
    """What the vehicle loop measures, in NED (x north, y east, z down; z = 0 is the ground).

    ``t`` is the time since boot [s] (``time_boot_ms`` of the telemetry), ``attitude`` the
    Euler angles ``(roll, pitch, yaw)`` [rad], ``rates`` the body rates ``(p, q, r)`` [rad/s].
    """

    t: float
    position: Vec3
    velocity: Vec3
    attitude: Vec3 = (0.0, 0.0, 0.0)
    rates: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Target:
    """A fully resolved target for the position controller (NED; yaw in radians)."""

    position: Vec3
    velocity: Vec3 = (0.0, 0.0, 0.0)
    acceleration: Vec3 = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    source: str = "team"


@dataclass(frozen=True)
class Envelope:
    """Admissible setpoints: a larger one is rejected (STATUSTEXT, counted), never clipped.

    ``max_distance`` is horizontal from home [m]; the altitude above home must lie in
    ``[-max_below_home, max_altitude]``; speeds [m/s] and accelerations [m/s^2] are norms.
    """

    max_distance: float = 1000.0
    max_altitude: float = 500.0
    max_below_home: float = 1.0
    max_speed: float = 20.0
    max_acceleration: float = 15.0
    max_yaw_rate: float = 2.0 * math.pi


def _default_destinations(system_id: int) -> tuple[tuple[str, int], ...]:
    return (("127.0.0.1", 14540 + system_id - 1), ("127.0.0.1", 14550))


@dataclass
class EndpointConfig:
    """Ports, identity and behaviour of one vehicle endpoint.

    ``bind`` is the local (host, port) of the endpoint's only socket; the default follows PX4
    SITL (14580 + i - 1), port 0 lets the system choose.  ``destinations`` default to the
    developer-API port 14540 + i - 1 and the ground-station port 14550 on 127.0.0.1.  ``home``
    is (latitude [deg], longitude [deg], altitude AMSL [m]) of the local origin (PX4 SITL's
    default).  ``signing_key`` (32 bytes) turns MAVLink 2 signing on; ``tlog`` is the path of
    the traffic log.  ``record_arrivals`` keeps the kernel receive time (``SO_TIMESTAMP``,
    wall clock, on Linux) of every accepted setpoint in :attr:`VehicleEndpoint.arrivals`, to
    measure a stream's rate and jitter where the vehicle sees it.
    """

    system_id: int = 1
    component_id: int = 1
    bind: tuple[str, int] | None = None
    destinations: tuple[tuple[str, int], ...] | None = None
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)
    offboard_loss_timeout: float = 1.0
    stream_max_age: float = 0.5
    envelope: Envelope = field(default_factory=Envelope)
    rates: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_RATES))
    signing_key: bytes | None = None
    tlog: Path | None = None
    armed: bool = True
    mode: str = "mission"
    hover_thrust: float = 0.5
    takeoff_altitude: float = 2.5
    climb_speed: float = 1.5
    land_speed: float = 0.7
    statustext_per_s: float = 5.0
    record_arrivals: bool = False

    def __post_init__(self) -> None:
        if not 1 <= int(self.system_id) <= 250:
            raise ValueError(f"system id must be in 1..250, got {self.system_id}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {sorted(MODES)}, got {self.mode!r}")
        if self.bind is None:
            self.bind = ("127.0.0.1", 14580 + int(self.system_id) - 1)
        if self.destinations is None:
            self.destinations = _default_destinations(int(self.system_id))
        for name in self.rates:
            if name not in DEFAULT_RATES:
                raise ValueError(f"no telemetry stream named {name!r}")
        if not self.offboard_loss_timeout > 0.0:
            raise ValueError("the offboard loss timeout must be positive")


@dataclass
class _Setpoint:
    """The last accepted external setpoint, as received (per-axis flags, raw values)."""

    kind: str  # "local" or "attitude"
    mask: int
    pos: list[float]
    vel: list[float]
    acc: list[float]
    use_p: list[bool]
    use_v: list[bool]
    use_a: list[bool]
    yaw: float | None
    yaw_rate: float | None


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


def _norm(v) -> float:
    return math.sqrt(sum(c * c for c in v))


def _quat_to_euler(q) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _thrust_acceleration(roll: float, pitch: float, yaw: float, specific: float, g: float):
    """NED acceleration of a rigid body with specific thrust ``specific`` along body -z."""
    sf, cf = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    sp, cp = math.sin(yaw), math.cos(yaw)
    # third column of the body-to-NED rotation J_1 (3.4), times -specific, plus gravity
    bz = (cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct)
    return (-specific * bz[0], -specific * bz[1], g - specific * bz[2])


class VehicleEndpoint:
    """One vehicle's MAVLink side (module docstring); drive it with :meth:`service`.

    Parameters
    ----------
    config : EndpointConfig
        Identity, ports, rates, behaviour.
    g : float
        Gravity [m/s^2] used to turn attitude/thrust targets into accelerations.
    """

    def __init__(self, config: EndpointConfig, g: float = 9.81) -> None:
        self.config = config
        self.g = float(g)
        self.sid = int(config.system_id)
        self.mav, self._sink = new_mav(self.sid, config.component_id)
        if config.signing_key is not None:
            enable_signing(
                self.mav,
                config.signing_key,
                link_id=self.sid,
                accept_unsigned=(mavlink.MAVLINK_MSG_ID_HEARTBEAT,),
            )
        self.parser = DatagramParser(self.mav)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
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
        self.armed = bool(config.armed)
        self.mode = config.mode
        self.stats = {
            "datagrams": 0,
            "messages": 0,
            "bad": 0,
            "ignored": 0,
            "rejected": 0,
            "setpoints": 0,
            "commands": 0,
            "unsigned_refused": 0,
        }
        self._intervals = {k: (1.0 / v if v > 0 else None) for k, v in DEFAULT_RATES.items()}
        for k, v in config.rates.items():
            self._intervals[k] = 1.0 / v if v > 0 else None
        self._due: dict[str, float] = {}
        self._setpoint: _Setpoint | None = None
        self._setpoint_time = -math.inf
        self._hold: tuple[Vec3, float] | None = None
        self._carrot_p = [0.0, 0.0, 0.0]
        self._carrot_v = [0.0, 0.0, 0.0]
        self._carrot_yaw = 0.0
        self._carrot_mask: tuple | None = None
        self._climb_z = 0.0
        self._goal_z = 0.0
        self._last_now: float | None = None
        self._text_tokens = config.statustext_per_s
        self._text_time = -math.inf
        self._state: VehicleState | None = None
        self._now = 0.0
        self._mode_changed = True
        self.target: Target | None = None
        self.mode_log: list[tuple[float, str]] = []

    # ------------------------------------------------------------------ public interface
    def service(self, now: float, state: VehicleState, reference: Target) -> Target:
        """One control step: receive and act, send due telemetry, return the active target.

        Parameters
        ----------
        now : float
            Monotonic time [s] (wall clock in real time); drives timeouts and telemetry rates.
        state : VehicleState
            The vehicle's current state.
        reference : Target
            The team reference the vehicle follows outside OFFBOARD.
        """
        dt = 0.0 if self._last_now is None else min(max(now - self._last_now, 0.0), 0.1)
        self._last_now = now
        self._now = now
        self._state = state
        if self.target is None:
            self._capture_hold()
        self._receive()
        if (
            self.mode == "offboard"
            and now - self._setpoint_time > self.config.offboard_loss_timeout
        ):
            self._set_mode("hold")
            self._statustext(
                "Offboard setpoints lost: holding position", mavlink.MAV_SEVERITY_WARNING
            )
        target = self._resolve(dt, state, reference)
        self.target = target
        self._send_telemetry(now, state)
        return target

    def poll(self, now: float) -> None:
        """Handle pending datagrams at time ``now`` (same clock as :meth:`service`), with the
        state given to the last :meth:`service`."""
        if self._state is not None:
            self._now = max(self._now, now)
            self._receive()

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

    @property
    def custom_mode(self) -> int:
        main, sub = MODES[self.mode]
        return px4_custom_mode(main, sub)

    @property
    def setpoint_age(self) -> float:
        """Seconds since the last accepted external setpoint (inf if none)."""
        return self._now - self._setpoint_time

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

    def _handle(self, kind: str, msg, addr) -> None:
        if kind == "HEARTBEAT":
            return
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            if msg.target_system in (0, self.sid):
                self._on_local_target(msg)
            return
        if kind == "SET_ATTITUDE_TARGET":
            if msg.target_system in (0, self.sid):
                self._on_attitude_target(msg)
            return
        if kind == "SET_MODE":
            if msg.target_system == self.sid:
                main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
                self._do_set_mode(main, sub)
            return
        if kind == "COMMAND_LONG":
            if msg.target_system not in (0, self.sid):
                return
            self.stats["commands"] += 1
            result = self._on_command(msg, addr)
            ack = self.mav.command_ack_encode(
                msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
            self._send_to(ack, [addr])
            if msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE and result == 0:
                self._send_named(_NAMES_BY_ID[int(msg.param1)], [addr])
            elif msg.command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES and result == 0:
                self._send_named("AUTOPILOT_VERSION", [addr])

    def _on_command(self, msg, addr) -> int:
        c = msg.command
        M = mavlink
        required = _REQUIRED_PARAMS.get(c, ())
        if not _finite(*(getattr(msg, f"param{k}") for k in required)):
            return M.MAV_RESULT_DENIED  # NaN/inf where a value is required (unused may be NaN)
        if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 >= 0.5:
                if not self.armed:
                    self.armed = True
                    if self.mode == "mission":
                        self._set_mode("hold")
                    self._mode_changed = True
                    self._statustext("Armed", M.MAV_SEVERITY_INFO)
                return M.MAV_RESULT_ACCEPTED
            if self.armed and not self._landed() and msg.param2 != _FORCE_DISARM:
                self._statustext("Disarm refused: not landed", M.MAV_SEVERITY_WARNING)
                return M.MAV_RESULT_DENIED
            if self.armed:
                self.armed = False
                self._mode_changed = True
                self._statustext("Disarmed", M.MAV_SEVERITY_INFO)
            return M.MAV_RESULT_ACCEPTED
        if c == M.MAV_CMD_NAV_TAKEOFF:
            if not self.armed:
                self._statustext("Takeoff denied: disarmed", M.MAV_SEVERITY_WARNING)
                return M.MAV_RESULT_DENIED
            home_alt = self.config.home[2]
            alt = msg.param7 - home_alt if math.isfinite(msg.param7) else math.nan
            if not math.isfinite(alt) or alt <= 0.0:
                alt = self.config.takeoff_altitude
            if alt > self.config.envelope.max_altitude:
                return M.MAV_RESULT_DENIED
            self._goal_z = -alt
            self._climb_z = self._state.position[2]
            self._set_mode("takeoff", capture=True)
            return M.MAV_RESULT_ACCEPTED
        if c == M.MAV_CMD_NAV_LAND:
            if not self.armed:
                return M.MAV_RESULT_DENIED
            self._climb_z = self._state.position[2]
            self._goal_z = 0.0
            self._set_mode("land", capture=True)
            return M.MAV_RESULT_ACCEPTED
        if c == M.MAV_CMD_DO_SET_MODE:
            if not (int(msg.param1) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                return M.MAV_RESULT_UNSUPPORTED
            sub = int(msg.param3) if math.isfinite(msg.param3) else 0
            return self._do_set_mode(int(msg.param2), sub)
        if c == M.MAV_CMD_REQUEST_MESSAGE:
            return (
                M.MAV_RESULT_ACCEPTED
                if int(msg.param1) in _NAMES_BY_ID
                else M.MAV_RESULT_UNSUPPORTED
            )
        if c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return M.MAV_RESULT_ACCEPTED
        if c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = _NAMES_BY_ID.get(int(msg.param1))
            if name is None or name == "AUTOPILOT_VERSION":
                return M.MAV_RESULT_UNSUPPORTED
            us = msg.param2
            if not math.isfinite(us):
                return M.MAV_RESULT_DENIED
            if us < 0:
                self._intervals[name] = None
            elif us == 0:
                rate = DEFAULT_RATES[name]
                self._intervals[name] = 1.0 / rate
            else:
                self._intervals[name] = max(us * 1e-6, 0.01)  # at most 100 Hz
            self._due.pop(name, None)
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_UNSUPPORTED

    def _do_set_mode(self, main: int, sub: int) -> int:
        M = mavlink
        if main == PX4_MAIN_OFFBOARD:
            if self.setpoint_age > self.config.stream_max_age:
                self._statustext("Offboard refused: no setpoint stream", M.MAV_SEVERITY_WARNING)
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            if self.mode != "offboard":
                self._reset_carrot()
                self._set_mode("offboard")
            return M.MAV_RESULT_ACCEPTED
        if main == PX4_MAIN_POSCTL:
            self._set_mode("posctl", capture=self.mode != "posctl")
            return M.MAV_RESULT_ACCEPTED
        if main == PX4_MAIN_AUTO and sub == PX4_AUTO_LOITER:
            self._set_mode("hold", capture=self.mode != "hold")
            return M.MAV_RESULT_ACCEPTED
        if main == PX4_MAIN_AUTO and sub == PX4_AUTO_MISSION:
            self._set_mode("mission")
            return M.MAV_RESULT_ACCEPTED
        if main == PX4_MAIN_AUTO and sub == PX4_AUTO_LAND:
            if not self.armed:
                return M.MAV_RESULT_DENIED
            self._climb_z = self._state.position[2]
            self._goal_z = 0.0
            self._set_mode("land", capture=True)
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_UNSUPPORTED

    # ------------------------------------------------------------------ setpoints
    def _reject(self, why: str) -> None:
        self.stats["rejected"] += 1
        self._statustext(f"Setpoint rejected: {why}", mavlink.MAV_SEVERITY_WARNING)

    def _on_local_target(self, msg) -> None:
        mask = int(msg.type_mask)
        if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
            self._reject(f"frame {msg.coordinate_frame} unsupported (LOCAL_NED only)")
            return
        if mask & FORCE_SETPOINT:
            self._reject("force setpoints unsupported")
            return
        pos = [msg.x, msg.y, msg.z]
        vel = [msg.vx, msg.vy, msg.vz]
        acc = [msg.afx, msg.afy, msg.afz]
        use_p = [not mask & (1 << k) for k in range(3)]
        use_v = [not mask & (8 << k) for k in range(3)]
        use_a = [not mask & (64 << k) for k in range(3)]
        yaw = None if mask & IGNORE_YAW else float(msg.yaw)
        yaw_rate = None if (mask & IGNORE_YAW_RATE or yaw is not None) else float(msg.yaw_rate)
        used = [p for p, u in zip(pos, use_p, strict=True) if u]
        used += [v for v, u in zip(vel, use_v, strict=True) if u]
        used += [a for a, u in zip(acc, use_a, strict=True) if u]
        used += [x for x in (yaw, yaw_rate) if x is not None]
        if not (any(use_p) or any(use_v) or any(use_a)):
            self._reject("type_mask ignores position, velocity and acceleration")
            return
        if not _finite(*used):
            self._reject("NaN or infinite value")
            return
        env = self.config.envelope
        if use_p[0] and use_p[1] and math.hypot(pos[0], pos[1]) > env.max_distance:
            self._reject("position beyond the envelope")
            return
        if use_p[2] and not (-env.max_altitude <= pos[2] <= env.max_below_home):
            self._reject("altitude outside the envelope")
            return
        if _norm([v for v, u in zip(vel, use_v, strict=True) if u]) > env.max_speed:
            self._reject("velocity beyond the envelope")
            return
        if _norm([a for a, u in zip(acc, use_a, strict=True) if u]) > env.max_acceleration:
            self._reject("acceleration beyond the envelope")
            return
        if yaw_rate is not None and abs(yaw_rate) > env.max_yaw_rate:
            self._reject("yaw rate beyond the envelope")
            return
        self._accept(_Setpoint("local", mask, pos, vel, acc, use_p, use_v, use_a, yaw, yaw_rate))

    def _on_attitude_target(self, msg) -> None:
        mask = int(msg.type_mask)
        rates_used = (~mask) & (ATT_IGNORE_ROLL_RATE | ATT_IGNORE_PITCH_RATE | ATT_IGNORE_YAW_RATE)
        if mask & ATT_IGNORE_ATTITUDE:
            if rates_used:
                self._reject("body-rate targets unsupported")
                return
            roll, pitch, yaw = self._state.attitude
        else:
            q = [float(c) for c in msg.q]
            if not _finite(*q) or abs(_norm(q) - 1.0) > 0.05:
                self._reject("attitude quaternion not finite or not unit")
                return
            roll, pitch, yaw = _quat_to_euler([c / _norm(q) for c in q])
        thrust = self.config.hover_thrust if mask & ATT_IGNORE_THRUST else float(msg.thrust)
        if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
            self._reject("thrust not in [0, 1]")
            return
        specific = thrust / self.config.hover_thrust * self.g
        acc = list(_thrust_acceleration(roll, pitch, yaw, specific, self.g))
        if _norm(acc) > self.config.envelope.max_acceleration:
            self._reject("attitude/thrust beyond the acceleration envelope")
            return
        no = [False, False, False]
        self._accept(
            _Setpoint(
                "attitude", mask, [0.0] * 3, [0.0] * 3, acc, no, list(no), [True] * 3, yaw, None
            )
        )

    def _accept(self, sp: _Setpoint) -> None:
        self.stats["setpoints"] += 1
        key = (sp.kind, tuple(sp.use_p), tuple(sp.use_v), tuple(sp.use_a))
        if self._carrot_mask != key and self.mode == "offboard":
            self._reset_carrot()
        self._carrot_mask = key
        self._setpoint = sp
        self._setpoint_time = self._now
        if self._kernel_ts:
            self.arrivals.append(self._arrival)

    def _reset_carrot(self) -> None:
        st = self._state
        self._carrot_p = list(st.position)
        self._carrot_v = list(st.velocity)
        self._carrot_yaw = st.attitude[2]

    # ------------------------------------------------------------------ targets
    def _landed(self) -> bool:
        st = self._state
        return st.position[2] > -0.15 and _norm(st.velocity) < 0.3

    def _capture_hold(self) -> None:
        st = self._state
        self._hold = (tuple(st.position), st.attitude[2])

    def _set_mode(self, mode: str, capture: bool = False) -> None:
        if capture or (mode in ("hold", "posctl") and self.mode not in ("hold", "posctl")):
            self._capture_hold()
        if mode != self.mode:
            self.mode = mode
            self._mode_changed = True
            self.mode_log.append((self._now, mode))
            self._statustext(f"Mode {mode.upper()}", mavlink.MAV_SEVERITY_INFO)

    def _resolve(self, dt: float, st: VehicleState, reference: Target) -> Target:
        mode = self.mode
        if mode == "mission":
            return reference
        if mode == "offboard" and self._setpoint is not None:
            return self._offboard_target(dt)
        (hx, hy, hz), hyaw = self._hold
        if mode in ("takeoff", "land"):
            speed = self.config.climb_speed if mode == "takeoff" else self.config.land_speed
            step = speed * dt
            err = self._goal_z - self._climb_z
            self._climb_z += max(-step, min(step, err))
            vz = 0.0 if abs(err) <= step else math.copysign(speed, err)
            if mode == "takeoff" and abs(st.position[2] - self._goal_z) < 0.2 and vz == 0.0:
                self._hold = ((hx, hy, self._goal_z), hyaw)
                self._set_mode("hold")
            if mode == "land" and vz == 0.0 and self._landed():
                self.armed = False
                self._mode_changed = True
                self._statustext("Landed: disarmed", mavlink.MAV_SEVERITY_INFO)
                self._hold = ((hx, hy, 0.0), hyaw)
                self._set_mode("hold")
            return Target((hx, hy, self._climb_z), (0.0, 0.0, vz), (0.0, 0.0, 0.0), hyaw, mode)
        return Target((hx, hy, hz), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), hyaw, mode)

    def _offboard_target(self, dt: float) -> Target:
        sp = self._setpoint
        cp, cv = self._carrot_p, self._carrot_v
        pos, vel, acc = [0.0] * 3, [0.0] * 3, [0.0] * 3
        for k in range(3):
            a = sp.acc[k] if sp.use_a[k] else 0.0
            if sp.use_p[k]:
                v = sp.vel[k] if sp.use_v[k] else 0.0
                cp[k], cv[k] = sp.pos[k], v
            elif sp.use_v[k]:
                cv[k] = sp.vel[k]
                cp[k] += cv[k] * dt
            elif sp.use_a[k]:
                cv[k] += a * dt
                cp[k] += cv[k] * dt
            else:
                cv[k] = 0.0
            pos[k], vel[k], acc[k] = cp[k], cv[k], a
        if sp.yaw is not None:
            self._carrot_yaw = sp.yaw
        elif sp.yaw_rate is not None:
            self._carrot_yaw += sp.yaw_rate * dt
        return Target(tuple(pos), tuple(vel), tuple(acc), self._carrot_yaw, "offboard")

    # ------------------------------------------------------------------ sending
    def _send_to(self, msg, addrs) -> None:
        buf = pack(self.mav, self._sink, msg)
        if self.tlog is not None:
            self.tlog.write(buf)
        for addr in addrs:
            try:
                self.sock.sendto(buf, addr)
            except OSError:
                pass

    def _broadcast(self, msg) -> None:
        self._send_to(msg, self.destinations + self.peers)

    def _statustext(self, text: str, severity: int) -> None:
        now = self._now
        rate = self.config.statustext_per_s
        self._text_tokens = min(rate, self._text_tokens + (now - self._text_time) * rate)
        self._text_time = now
        if self._text_tokens < 1.0:
            return
        self._text_tokens -= 1.0
        self._broadcast(self.mav.statustext_encode(severity, text.encode("ascii", "replace")[:50]))

    def _send_telemetry(self, now: float, st: VehicleState) -> None:
        if self._mode_changed:
            self._mode_changed = False
            self._due["HEARTBEAT"] = now
        for name, interval in self._intervals.items():
            if interval is None:
                continue
            due = self._due.get(name, now)
            if now >= due:
                self._send_named(name, None)
                # keep the cadence, but never try to catch up more than one period
                self._due[name] = max(due + interval, now)

    def _send_named(self, name: str, addrs) -> None:
        msg = self._encode(name, self._state)
        if addrs is None:
            self._broadcast(msg)
        else:
            self._send_to(msg, addrs)

    def _encode(self, name: str, st: VehicleState):
        M = mavlink
        mav = self.mav
        t_ms = int(max(st.t, 0.0) * 1000) & 0xFFFFFFFF
        x, y, z = st.position
        vx, vy, vz = st.velocity
        if name == "HEARTBEAT":
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            if self.mode != "posctl":
                base |= M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_AUTO_ENABLED * (
                    self.mode != "offboard"
                )
            if self.armed:
                base |= M.MAV_MODE_FLAG_SAFETY_ARMED
            status = M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
            return mav.heartbeat_encode(
                M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, self.custom_mode, status
            )
        if name == "SYS_STATUS":
            return mav.sys_status_encode(
                _SENSORS, _SENSORS, _SENSORS, 0, 16_000, -1, 100,
                0, min(self.stats["bad"], 65535), 0, 0, 0, 0,
            )  # fmt: skip
        if name == "EXTENDED_SYS_STATE":
            if not self.armed:
                landed = M.MAV_LANDED_STATE_ON_GROUND
            elif self.mode == "takeoff":
                landed = M.MAV_LANDED_STATE_TAKEOFF
            elif self.mode == "land":
                landed = M.MAV_LANDED_STATE_LANDING
            else:
                landed = M.MAV_LANDED_STATE_IN_AIR
            return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, landed)
        if name == "ATTITUDE":
            r, p, yw = st.attitude
            return mav.attitude_encode(t_ms, r, p, yw, *st.rates)
        if name == "LOCAL_POSITION_NED":
            return mav.local_position_ned_encode(t_ms, x, y, z, vx, vy, vz)
        if name == "GLOBAL_POSITION_INT":
            lat, lon, alt = self.geodetic(st.position)
            hdg = int(math.degrees(st.attitude[2]) * 100) % 36000
            return mav.global_position_int_encode(
                t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                int(round(-z * 1000)), int(round(vx * 100)), int(round(vy * 100)),
                int(round(vz * 100)), hdg,
            )  # fmt: skip
        if name == "POSITION_TARGET_LOCAL_NED":
            tg = self.target
            return mav.position_target_local_ned_encode(
                t_ms, M.MAV_FRAME_LOCAL_NED, IGNORE_YAW_RATE,
                *tg.position, *tg.velocity, *tg.acceleration, tg.yaw, 0.0,
            )  # fmt: skip
        if name == "HOME_POSITION":
            lat, lon, alt = self.config.home
            return mav.home_position_encode(
                int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(time.time() * 1e6),
            )  # fmt: skip
        if name == "AUTOPILOT_VERSION":
            return mav.autopilot_version_encode(
                _CAPABILITIES, (1 << 24) | (15 << 16) | (0xFF), 0, 0, 0,
                [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sid,
            )  # fmt: skip
        raise KeyError(name)

    def geodetic(self, position: Vec3) -> tuple[float, float, float]:
        """(lat [deg], lon [deg], alt AMSL [m]) of a NED position, flat earth about home."""
        lat0, lon0, alt0 = self.config.home
        lat = lat0 + math.degrees(position[0] / EARTH_RADIUS)
        lon = lon0 + math.degrees(position[1] / (EARTH_RADIUS * math.cos(math.radians(lat0))))
        return lat, lon, alt0 - position[2]
