"""Telemetry streams of the vehicle: rates, SET/GET_MESSAGE_INTERVAL, encoders, STATUSTEXT.

:class:`Streams` keeps each stream's interval and next due time (no sockets):
``due(now)`` lists the streams to send now; ``set_interval`` / ``interval_us`` implement
MAV_CMD_SET_MESSAGE_INTERVAL / MAV_CMD_GET_MESSAGE_INTERVAL.  :func:`encode` packs one message
of the vehicle's current state with pymavlink (``src`` is the endpoint: state, mode, armed,
navigator, home).  :class:`StatusTexts` is the STATUSTEXT queue: a text repeated while it was
sent less than ``dedup_s`` ago is suppressed (counted), the rate is bounded, and essential texts
(mode and arming changes, failsafes) jump the queue and are never dropped, so a flood of
rejected setpoints cannot crowd them out.
"""

from __future__ import annotations

import math
import time

from refswarm.comms.mavlink.geodesy import deg_e7, to_global
from refswarm.comms.mavlink.offboard import euler_to_quat
from refswarm.comms.mavlink.protocol import IGNORE_YAW_RATE, mavlink

M = mavlink

#: default rates [Hz] (0: only on request)
DEFAULT_RATES = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 2.0,
    "ATTITUDE": 20.0,
    "ATTITUDE_QUATERNION": 10.0,
    "LOCAL_POSITION_NED": 20.0,
    "GLOBAL_POSITION_INT": 10.0,
    "POSITION_TARGET_LOCAL_NED": 10.0,
    "HOME_POSITION": 0.5,
    "GPS_RAW_INT": 2.0,
    "SYSTEM_TIME": 1.0,
    "BATTERY_STATUS": 1.0,
    "VFR_HUD": 4.0,
    "ALTITUDE": 4.0,
    "MISSION_CURRENT": 1.0,
    "ODOMETRY": 10.0,
    "AUTOPILOT_VERSION": 0.0,
}
MSG_IDS = {name: getattr(M, f"MAVLINK_MSG_ID_{name}") for name in DEFAULT_RATES}
NAMES_BY_ID = {v: k for k, v in MSG_IDS.items()}

SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
    | M.MAV_SYS_STATUS_PREARM_CHECK
)
#: what the vehicle really implements (AUTOPILOT_VERSION.capabilities)
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
BATTERY_VOLTAGE_MV = 16_200  # a 4S pack at rest; the battery is not simulated (always full)


class Streams:
    """Intervals and due times of the telemetry streams."""

    def __init__(self, rates: dict[str, float] | None = None) -> None:
        self.intervals: dict[str, float | None] = {}
        for name, rate in DEFAULT_RATES.items():
            self.intervals[name] = 1.0 / rate if rate > 0 else None
        for name, rate in (rates or {}).items():
            if name not in DEFAULT_RATES:
                raise ValueError(f"no telemetry stream named {name!r}")
            self.intervals[name] = 1.0 / rate if rate > 0 else None
        self._due: dict[str, float] = {}

    def due(self, now: float) -> list[str]:
        out = []
        for name, interval in self.intervals.items():
            if interval is None:
                continue
            due = self._due.get(name, now)
            if now >= due:
                out.append(name)
                # keep the cadence, but never try to catch up more than one period
                self._due[name] = max(due + interval, now)
        return out

    def send_now(self, name: str, now: float) -> None:
        self._due[name] = now

    def set_interval(self, msg_id: int, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 stops, 0 restores the default, else microseconds."""
        name = NAMES_BY_ID.get(int(msg_id))
        if name is None or name == "AUTOPILOT_VERSION":
            return M.MAV_RESULT_UNSUPPORTED
        if not math.isfinite(interval_us):
            return M.MAV_RESULT_DENIED
        if interval_us < 0:
            self.intervals[name] = None
        elif interval_us == 0:
            rate = DEFAULT_RATES[name]
            self.intervals[name] = 1.0 / rate if rate > 0 else None
        else:
            self.intervals[name] = max(interval_us * 1e-6, 0.01)  # at most 100 Hz
        self._due.pop(name, None)
        return M.MAV_RESULT_ACCEPTED

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL's value: microseconds, -1 if stopped, 0 if not available."""
        name = NAMES_BY_ID.get(int(msg_id))
        if name is None:
            return 0
        interval = self.intervals[name]
        return -1 if interval is None else int(round(interval * 1e6))


class StatusTexts:
    """STATUSTEXT queue (module docstring); :meth:`take` returns what may be sent now."""

    def __init__(self, per_s: float = 5.0, dedup_s: float = 5.0, depth: int = 20) -> None:
        self.per_s = per_s
        self.dedup_s = dedup_s
        self.depth = depth
        self.suppressed = 0
        self._tokens = per_s
        self._time: float | None = None
        self._last: dict[str, float] = {}
        self._essential: list[tuple[int, str]] = []
        self._other: list[tuple[int, str]] = []

    def post(self, text: str, severity: int, now: float, essential: bool = False) -> None:
        if not essential:
            last = self._last.get(text)
            self._last[text] = now
            if last is not None and now - last < self.dedup_s:
                self.suppressed += 1
                return
            if len(self._other) >= self.depth:
                self._other.pop(0)
                self.suppressed += 1
            self._other.append((severity, text))
        else:
            self._essential.append((severity, text))

    def take(self, now: float) -> list[tuple[int, str]]:
        if self._time is not None:
            self._tokens = min(self.per_s, self._tokens + (now - self._time) * self.per_s)
        self._time = now
        out = self._essential
        self._essential = []
        self._other.sort(key=lambda e: e[0])  # most severe first (stable among equals)
        while self._other and self._tokens >= 1.0:
            self._tokens -= 1.0
            out.append(self._other.pop(0))
        return out


def encode(name: str, src):
    """One telemetry message of ``src`` (the endpoint) packed by ``src.mav``."""
    mav = src.mav
    st = src.state
    nav = src.nav
    t_ms = int(max(st.t, 0.0) * 1000) & 0xFFFFFFFF
    t_us = int(max(st.t, 0.0) * 1e6)
    x, y, z = st.position
    vx, vy, vz = st.velocity
    if name == "HEARTBEAT":
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if nav.mode != "posctl":
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_AUTO_ENABLED * (
                nav.mode != "offboard"
            )
        if nav.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_ACTIVE if nav.armed else M.MAV_STATE_STANDBY
        return mav.heartbeat_encode(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, src.custom_mode, status
        )
    if name == "SYS_STATUS":
        return mav.sys_status_encode(
            SENSORS, SENSORS, SENSORS, 0, BATTERY_VOLTAGE_MV, -1, 100,
            0, min(src.stats["bad"], 65535), 0, 0, 0, 0,
        )  # fmt: skip
    if name == "EXTENDED_SYS_STATE":
        return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, nav.landed_state)
    if name == "ATTITUDE":
        r, p, yw = st.attitude
        return mav.attitude_encode(t_ms, r, p, yw, *st.rates)
    if name == "ATTITUDE_QUATERNION":
        q = euler_to_quat(*st.attitude)
        return mav.attitude_quaternion_encode(t_ms, *q, *st.rates)
    if name == "LOCAL_POSITION_NED":
        return mav.local_position_ned_encode(t_ms, x, y, z, vx, vy, vz)
    if name == "ODOMETRY":
        q = euler_to_quat(*st.attitude)
        nan = [math.nan] * 21
        return mav.odometry_encode(
            t_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, x, y, z, q,
            *_body_velocity(st), *st.rates, nan, nan, 0, M.MAV_ESTIMATOR_TYPE_NAIVE, 100,
        )  # fmt: skip
    if name == "GLOBAL_POSITION_INT":
        lat, lon, alt = to_global(src.home, st.position)
        hdg = int(math.degrees(st.attitude[2]) * 100) % 36000
        return mav.global_position_int_encode(
            t_ms, deg_e7(lat), deg_e7(lon), int(round(alt * 1000)), int(round(-z * 1000)),
            int(round(vx * 100)), int(round(vy * 100)), int(round(vz * 100)), hdg,
        )  # fmt: skip
    if name == "GPS_RAW_INT":
        lat, lon, alt = to_global(src.home, st.position)
        speed = math.hypot(vx, vy)
        cog = int(math.degrees(math.atan2(vy, vx)) * 100) % 36000 if speed > 0.1 else 65535
        return mav.gps_raw_int_encode(
            t_us, M.GPS_FIX_TYPE_3D_FIX, deg_e7(lat), deg_e7(lon), int(round(alt * 1000)),
            80, 120, int(round(speed * 100)), cog, 12, int(round(alt * 1000)), 500, 800, 100, 0,
        )  # fmt: skip
    if name == "POSITION_TARGET_LOCAL_NED":
        tg = src.target
        return mav.position_target_local_ned_encode(
            t_ms, M.MAV_FRAME_LOCAL_NED, IGNORE_YAW_RATE,
            *tg.position, *tg.velocity, *tg.acceleration, tg.yaw, 0.0,
        )  # fmt: skip
    if name == "HOME_POSITION":
        lat, lon, alt = src.home
        return mav.home_position_encode(
            deg_e7(lat), deg_e7(lon), int(round(alt * 1000)),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(time.time() * 1e6),
        )  # fmt: skip
    if name == "SYSTEM_TIME":
        return mav.system_time_encode(int(time.time() * 1e6), t_ms)
    if name == "BATTERY_STATUS":
        cells = [BATTERY_VOLTAGE_MV] + [65535] * 9
        return mav.battery_status_encode(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells, -1, -1, -1,
            100, 0, M.MAV_BATTERY_CHARGE_STATE_OK,
        )  # fmt: skip
    if name == "VFR_HUD":
        _lat, _lon, alt = to_global(src.home, st.position)
        hdg = int(round(math.degrees(st.attitude[2]))) % 360
        throttle = 50 if nav.armed else 0
        return mav.vfr_hud_encode(math.hypot(vx, vy), math.hypot(vx, vy), hdg, throttle, alt, -vz)
    if name == "ALTITUDE":
        amsl = src.home[2] - z
        return mav.altitude_encode(t_us, amsl, amsl, -z, -z, -z, -z)
    if name == "MISSION_CURRENT":
        n = len(nav.mission)
        if n == 0:
            state = M.MISSION_STATE_NO_MISSION
        elif nav.mission_done:
            state = M.MISSION_STATE_COMPLETE
        elif nav.mode == "mission":
            state = M.MISSION_STATE_ACTIVE
        else:
            state = (
                M.MISSION_STATE_NOT_STARTED
                if nav.mission_current == 0
                else (M.MISSION_STATE_PAUSED)
            )
        return mav.mission_current_encode(nav.mission_current, n, state, int(nav.mode == "mission"))
    if name == "AUTOPILOT_VERSION":
        return mav.autopilot_version_encode(
            CAPABILITIES, (1 << 24) | (15 << 16) | (0xFF), 0, 0, 0,
            [0] * 8, [0] * 8, [0] * 8, 0, 0, src.sid,
        )  # fmt: skip
    raise KeyError(name)


def _body_velocity(st) -> tuple[float, float, float]:
    """NED velocity in body axes (the transpose of J_1 (3.4))."""
    r, p, y = st.attitude
    sf, cf, sp, cp, sy, cy = (math.sin(r), math.cos(r), math.sin(p), math.cos(p),
                              math.sin(y), math.cos(y))  # fmt: skip
    vn, ve, vd = st.velocity
    u = cp * cy * vn + cp * sy * ve - sp * vd
    v = (sf * sp * cy - cf * sy) * vn + (sf * sp * sy + cf * cy) * ve + sf * cp * vd
    w = (cf * sp * cy + sf * sy) * vn + (cf * sp * sy - sf * cy) * ve + cf * cp * vd
    return u, v, w
