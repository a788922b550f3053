"""The MAVLink command microservice: COMMAND_LONG and COMMAND_INT, each answered by COMMAND_ACK.

:func:`from_message` turns either message into one :class:`Command` (COMMAND_INT's ``x``/``y``
become degrees, its frame is kept; COMMAND_LONG positions are AMSL degrees, as PX4 reads them).
:class:`CommandHandler` executes a command against the navigator, the telemetry streams and the
mission store and returns ``(result, replies)``: the MAV_RESULT and the names of messages to
send back (REQUEST_MESSAGE).  No socket is touched.

Supported: COMPONENT_ARM_DISARM (400; 21196 forces a disarm in the air), NAV_TAKEOFF (22),
NAV_LAND (21), NAV_RETURN_TO_LAUNCH (20), DO_SET_MODE (176), DO_REPOSITION (192),
DO_ORBIT (34), DO_CHANGE_SPEED (178), MISSION_START (300), DO_SET_MISSION_CURRENT (224),
REQUEST_MESSAGE (512), SET_MESSAGE_INTERVAL (511), GET_MESSAGE_INTERVAL (510),
REQUEST_AUTOPILOT_CAPABILITIES (520).  Everything else is ``MAV_RESULT_UNSUPPORTED``
(DO_LAND_START included: there are no landing sequences).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from refswarm.comms.mavlink.geodesy import to_local
from refswarm.comms.mavlink.protocol import (
    PX4_AUTO_LAND,
    PX4_AUTO_LOITER,
    PX4_AUTO_MISSION,
    PX4_AUTO_RTL,
    PX4_AUTO_TAKEOFF,
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    PX4_MAIN_POSCTL,
    mavlink,
)
from refswarm.comms.mavlink.telemetry import NAMES_BY_ID

M = mavlink
FORCE_DISARM = 21196.0
#: parameters that must be finite (clients send NaN in unused ones)
REQUIRED = {
    M.MAV_CMD_DO_SET_MODE: (1, 2),
    M.MAV_CMD_REQUEST_MESSAGE: (1,),
    M.MAV_CMD_SET_MESSAGE_INTERVAL: (1, 2),
    M.MAV_CMD_GET_MESSAGE_INTERVAL: (1,),
    M.MAV_CMD_COMPONENT_ARM_DISARM: (1,),
    M.MAV_CMD_DO_CHANGE_SPEED: (2,),
    M.MAV_CMD_DO_SET_MISSION_CURRENT: (1,),
}
GLOBAL_RELATIVE = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
GLOBAL_AMSL = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT}
_INT32_MAX = 2**31 - 1


@dataclass(frozen=True)
class Command:
    """A command from COMMAND_LONG or COMMAND_INT; ``lat``/``lon`` in degrees (NaN if unset)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int = M.MAV_FRAME_GLOBAL
    is_int: bool = False

    def param(self, k: int) -> float:
        return self.params[k - 1]

    @property
    def lat(self) -> float:
        return self.params[4]

    @property
    def lon(self) -> float:
        return self.params[5]

    @property
    def alt(self) -> float:
        return self.params[6]


def from_message(msg) -> Command:
    """The :class:`Command` of a COMMAND_LONG or COMMAND_INT message."""
    if msg.get_type() == "COMMAND_INT":

        def deg(v: int) -> float:
            return math.nan if v == _INT32_MAX else v * 1e-7

        p = (msg.param1, msg.param2, msg.param3, msg.param4, deg(msg.x), deg(msg.y), msg.z)
        # non-positional commands carry plain numbers in x and y (e.g. REQUEST_MESSAGE)
        if int(msg.command) not in _POSITIONAL:
            p = p[:4] + (float(msg.x), float(msg.y), msg.z)
        return Command(int(msg.command), tuple(float(v) for v in p), int(msg.frame), True)
    p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
    return Command(int(msg.command), tuple(float(v) for v in p), M.MAV_FRAME_GLOBAL, False)


_POSITIONAL = {M.MAV_CMD_DO_REPOSITION, M.MAV_CMD_DO_ORBIT, M.MAV_CMD_NAV_TAKEOFF,
               M.MAV_CMD_NAV_LAND}  # fmt: skip


class CommandHandler:
    """Executes :class:`Command` objects (module docstring).

    ``offboard_ready()`` says whether a setpoint stream flows (PX4 refuses OFFBOARD without
    one); ``on_offboard()`` restarts the offboard carrot on entering the mode; ``missions`` is
    the :class:`refswarm.comms.mavlink.missions.MissionProtocol` (for the current item).
    """

    def __init__(self, nav, streams, missions, home, offboard_ready, on_offboard) -> None:
        self.nav = nav
        self.streams = streams
        self.missions = missions
        self.home = home
        self.offboard_ready = offboard_ready
        self.on_offboard = on_offboard

    def _text(self, text: str, severity: int = M.MAV_SEVERITY_WARNING) -> None:
        self.nav.events.append(("text", text, severity))

    def _position(self, cmd: Command) -> tuple[float, float, float] | None:
        """The local NED point of a positional command (None: the current position); the
        altitude (NaN: current) follows the COMMAND_INT frame, AMSL for COMMAND_LONG."""
        st = self.nav.state
        lat, lon, alt = cmd.lat, cmd.lon, cmd.alt
        if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0 and lon == 0):
            n, e = st.position[0], st.position[1]
        else:
            n, e, _ = to_local(self.home, lat, lon, self.home[2])
        if not math.isfinite(alt):
            d = st.position[2]
        elif cmd.is_int and cmd.frame in GLOBAL_RELATIVE:
            d = -alt
        else:
            d = self.home[2] - alt
        return n, e, d

    def execute(self, cmd: Command) -> tuple[int, list[str]]:
        c = cmd.command
        nav = self.nav
        if not all(math.isfinite(cmd.param(k)) for k in REQUIRED.get(c, ())):
            return M.MAV_RESULT_DENIED, []
        if cmd.is_int and c in _POSITIONAL and cmd.frame not in GLOBAL_RELATIVE | GLOBAL_AMSL:
            self._text(f"Command {c}: frame {cmd.frame} unsupported")
            return M.MAV_RESULT_UNSUPPORTED, []
        if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if cmd.param(1) >= 0.5:
                nav.arm()
                return M.MAV_RESULT_ACCEPTED, []
            if nav.armed and not nav.on_ground and cmd.param(2) != FORCE_DISARM:
                self._text("Disarm refused: not landed")
                return M.MAV_RESULT_DENIED, []
            nav.disarm()
            return M.MAV_RESULT_ACCEPTED, []
        if c == M.MAV_CMD_NAV_TAKEOFF:
            alt = None
            if math.isfinite(cmd.alt):
                rel = cmd.is_int and cmd.frame in GLOBAL_RELATIVE
                alt = cmd.alt if rel else cmd.alt - self.home[2]
                if alt <= 0:
                    alt = None
            if alt is not None and alt > 500.0:
                return M.MAV_RESULT_DENIED, []
            why = nav.takeoff(alt)
            if why:
                self._text(why)
                return M.MAV_RESULT_DENIED, []
            return M.MAV_RESULT_ACCEPTED, []
        if c == M.MAV_CMD_NAV_LAND:
            if not nav.armed:
                return M.MAV_RESULT_DENIED, []
            nav.land()
            return M.MAV_RESULT_ACCEPTED, []
        if c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            if not nav.armed:
                return M.MAV_RESULT_DENIED, []
            nav.rtl()
            return M.MAV_RESULT_ACCEPTED, []
        if c == M.MAV_CMD_DO_SET_MODE:
            if not (int(cmd.param(1)) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                return M.MAV_RESULT_UNSUPPORTED, []
            sub = int(cmd.param(3)) if math.isfinite(cmd.param(3)) else 0
            return self.set_mode(int(cmd.param(2)), sub), []
        if c == M.MAV_CMD_DO_REPOSITION:
            if not nav.armed:
                return M.MAV_RESULT_DENIED, []
            goal = self._position(cmd)
            yaw = (
                math.radians(cmd.param(4))
                if math.isfinite(cmd.param(4))
                else (nav.state.attitude[2])
            )
            speed = cmd.param(1) if math.isfinite(cmd.param(1)) and cmd.param(1) > 0 else None
            nav.hold_at(goal, yaw, speed)
            return M.MAV_RESULT_ACCEPTED, []
        if c == M.MAV_CMD_DO_ORBIT:
            if not nav.armed or nav.on_ground:
                return M.MAV_RESULT_DENIED, []
            radius = cmd.param(1)
            if not math.isfinite(radius) or not 1.0 <= abs(radius) <= 1000.0:
                self._text("Orbit refused: radius must be 1..1000 m")
                return M.MAV_RESULT_DENIED, []
            speed = cmd.param(2) if math.isfinite(cmd.param(2)) else 1.0
            speed = min(abs(speed), nav.p("MPC_XY_VEL_MAX"))
            yaw_mode = int(cmd.param(3)) if math.isfinite(cmd.param(3)) else 0
            nav.orbit(self._position(cmd), radius, speed, yaw_mode)
            return M.MAV_RESULT_ACCEPTED, []
        if c == M.MAV_CMD_DO_CHANGE_SPEED:
            speed = cmd.param(2)
            if speed == -2.0:
                nav.speed_override = None
            elif speed > 0:
                if speed > 20.0:
                    return M.MAV_RESULT_DENIED, []
                if int(cmd.param(1)) in (0, 1):  # airspeed / ground speed: horizontal
                    nav.speed_override = speed
            return M.MAV_RESULT_ACCEPTED, []
        if c == M.MAV_CMD_MISSION_START:
            if math.isfinite(cmd.param(1)) and cmd.param(1) > 0:
                if not self.missions.set_current(int(cmd.param(1))):
                    return M.MAV_RESULT_DENIED, []
                nav.set_mission(self.missions.items, self.missions.current)
                self.missions.changed = False
            return self.set_mode(PX4_MAIN_AUTO, PX4_AUTO_MISSION), []
        if c == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            if not self.missions.set_current(int(cmd.param(1))):
                return M.MAV_RESULT_DENIED, []
            nav.set_mission(self.missions.items, self.missions.current)
            self.missions.changed = False
            return M.MAV_RESULT_ACCEPTED, []
        if c == M.MAV_CMD_REQUEST_MESSAGE:
            name = NAMES_BY_ID.get(int(cmd.param(1)))
            return (M.MAV_RESULT_ACCEPTED, [name]) if name else (M.MAV_RESULT_UNSUPPORTED, [])
        if c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return M.MAV_RESULT_ACCEPTED, ["AUTOPILOT_VERSION"]
        if c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.streams.set_interval(int(cmd.param(1)), cmd.param(2)), []
        if c == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            if int(cmd.param(1)) not in NAMES_BY_ID:
                return M.MAV_RESULT_UNSUPPORTED, []
            return M.MAV_RESULT_ACCEPTED, [f"MESSAGE_INTERVAL:{int(cmd.param(1))}"]
        return M.MAV_RESULT_UNSUPPORTED, []

    def set_mode(self, main: int, sub: int) -> int:
        """A PX4 mode switch (DO_SET_MODE, SET_MODE); the MAV_RESULT."""
        nav = self.nav
        if main == PX4_MAIN_OFFBOARD:
            if not self.offboard_ready():
                self._text("Offboard refused: no setpoint stream")
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            if nav.mode != "offboard":
                self.on_offboard()
                nav.set_mode("offboard")
            return M.MAV_RESULT_ACCEPTED
        if main == PX4_MAIN_POSCTL and sub in (0, 1):
            if sub == 1:
                return M.MAV_RESULT_UNSUPPORTED  # orbit is entered by DO_ORBIT
            if nav.mode != "posctl":
                nav.hold_here("posctl")
            return M.MAV_RESULT_ACCEPTED
        if main == PX4_MAIN_AUTO and sub == PX4_AUTO_LOITER:
            if nav.mode != "hold":
                nav.hold_here()
            return M.MAV_RESULT_ACCEPTED
        if main == PX4_MAIN_AUTO and sub == PX4_AUTO_MISSION:
            why = nav.start_mission()
            if why:
                self._text(why)
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            return M.MAV_RESULT_ACCEPTED
        if main == PX4_MAIN_AUTO and sub == PX4_AUTO_LAND:
            if not nav.armed:
                return M.MAV_RESULT_DENIED
            nav.land()
            return M.MAV_RESULT_ACCEPTED
        if main == PX4_MAIN_AUTO and sub == PX4_AUTO_RTL:
            if not nav.armed:
                return M.MAV_RESULT_DENIED
            nav.rtl()
            return M.MAV_RESULT_ACCEPTED
        if main == PX4_MAIN_AUTO and sub == PX4_AUTO_TAKEOFF:
            why = nav.takeoff(None)
            if why:
                self._text(why)
                return M.MAV_RESULT_DENIED
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_UNSUPPORTED
