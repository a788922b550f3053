"""Flight modes as PX4 runs them: hold, takeoff, land, return, orbit, mission, offboard.

:class:`Navigator` is the vehicle's mode state machine, free of sockets and messages.  Each
control step :meth:`Navigator.update` takes the measured state and the team reference and
returns the :class:`Target` the position controller tracks.  Auto modes fly a "carrot"
(:class:`Approach`) that moves toward its goal with the speed and acceleration limits of the
PX4 parameters (``MPC_XY_CRUISE`` capped by ``MPC_XY_VEL_MAX``, ``MPC_Z_VEL_MAX_UP/DN``,
``MPC_ACC_HOR``, ``MPC_ACC_UP_MAX/DOWN_MAX``), read at every step so a PARAM_SET acts at once.

State reported as PX4 does (``landed_state``): ON_GROUND when disarmed or resting on the
ground (within :data:`GROUND_EPS` of ``z = 0``, the ground of the local frame, and not asked
to climb), TAKEOFF while a takeoff climbs, LANDING while a landing descends, IN_AIR otherwise.
Landing: the carrot descends at ``MPC_Z_VEL_MAX_DN`` above ``MPC_LAND_ALT1``, at
``MPC_LAND_SPEED`` below ``MPC_LAND_ALT2`` (linear between) and continues below the ground, so
the vehicle touches down at that speed; touchdown is declared after :data:`TOUCHDOWN_TIME` on
the ground, the target then rests on the ground and the vehicle disarms ``COM_DISARM_LAND``
seconds later.

``events`` collects what the endpoint must announce: ``("text", text, severity)``,
``("reached", seq)``, ``("current", seq)``, ``("mode", name)``, and on the Master of a team
(``team_mission``) ``("team_start", seq)``: the uploaded mission is to be flown by the whole
team from item ``seq`` (docs/mavlink.md): MISSION mode then flies the team reference, which
follows the mission once the route decision is applied, and the team's progress moves the
mission on (:class:`refswarm.comms.mavlink.team_mission.TeamProgress`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from refswarm.comms.mavlink.geodesy import to_local
from refswarm.comms.mavlink.missions import MissionItem
from refswarm.comms.mavlink.protocol import mavlink

M = mavlink
Vec3 = tuple[float, float, float]
GROUND_EPS = 0.05  # [m] within this of z = 0 the vehicle is on the ground
TOUCHDOWN_TIME = 0.3  # [s] on the ground, not moving, before a landing is declared
SINK_BELOW_GROUND = 0.3  # [m] a landing carrot goes this far below the ground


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


def _toward(value: float, goal: float, step: float) -> float:
    return goal if abs(goal - value) <= step else value + math.copysign(step, goal - value)


class Approach:
    """A carrot moving toward a goal under speed and acceleration limits (a trapezoid-like
    profile: it brakes at the largest admissible rate so that it stops on the goal)."""

    def __init__(self, position: Vec3, velocity: Vec3 = (0.0, 0.0, 0.0)) -> None:
        self.p = list(position)
        self.v = list(velocity)
        self.a = [0.0, 0.0, 0.0]  # the last step's acceleration (fed forward)

    def step(self, goal: Vec3, dt: float, v_xy: float, v_up: float, v_dn: float,
             a_xy: float, a_up: float, a_dn: float) -> tuple[Vec3, Vec3]:  # fmt: skip
        p, v = self.p, self.v
        before = list(v)
        dx, dy = goal[0] - p[0], goal[1] - p[1]
        dist = math.hypot(dx, dy)
        speed = min(v_xy, math.sqrt(2.0 * a_xy * dist))
        want = (dx / dist * speed, dy / dist * speed) if dist > 1e-9 else (0.0, 0.0)
        ex, ey = want[0] - v[0], want[1] - v[1]
        e = math.hypot(ex, ey)
        k = min(1.0, a_xy * dt / e) if e > 0 else 0.0
        v[0] += ex * k
        v[1] += ey * k
        if dist <= math.hypot(v[0], v[1]) * dt or dist < 1e-6:
            p[0], p[1], v[0], v[1] = goal[0], goal[1], 0.0, 0.0
        else:
            p[0] += v[0] * dt
            p[1] += v[1] * dt
        dz = goal[2] - p[2]
        down = dz > 0.0
        vmax, amax = (v_dn, a_dn) if down else (v_up, a_up)
        want_z = math.copysign(min(vmax, math.sqrt(2.0 * amax * abs(dz))), dz)
        v[2] = _toward(v[2], want_z, amax * dt)
        if abs(dz) <= abs(v[2]) * dt or abs(dz) < 1e-6:
            p[2], v[2] = goal[2], 0.0
        else:
            p[2] += v[2] * dt
        a = [(v[k] - before[k]) / dt if dt > 0 else 0.0 for k in range(3)]
        ah = math.hypot(a[0], a[1])
        if ah > a_xy:  # a snap onto the goal is not an acceleration to feed forward
            a[0], a[1] = a[0] * a_xy / ah, a[1] * a_xy / ah
        a[2] = max(-a_up, min(a_dn, a[2]))
        self.a = a
        return (p[0], p[1], p[2]), (v[0], v[1], v[2])

    def at(self, goal: Vec3, tol: float = 1e-6) -> bool:
        return math.dist(self.p, goal) <= tol and math.hypot(*self.v) <= tol


class Navigator:
    """The mode state machine (module docstring).

    Parameters
    ----------
    params : ParameterTable
        The vehicle's parameters (read at every step).
    home : (lat, lon, alt AMSL)
        The local origin.
    team_reference : bool
        True if the reference given to :meth:`update` is a real mission (a team run, a
        ``--circle``): MISSION mode then flies it when no mission was uploaded.
    """

    def __init__(self, params, home, team_reference: bool = False, mode: str = "hold",
                 armed: bool = True) -> None:  # fmt: skip
        self.params = params
        self.home = tuple(home)
        self.team_reference = team_reference
        self.team_mission = False  # the Master of a team: missions are flown by the team
        self.mode = mode
        self.armed = armed
        self.events: list[tuple] = []
        self.mission: list[MissionItem] = []
        self.mission_current = 0
        self.mission_done = False
        self.speed_override: float | None = None
        self.offboard = None  # OffboardTracker, set by the endpoint
        self.offboard_target = None  # callable(dt) -> Target
        self.landed_state = M.MAV_LANDED_STATE_ON_GROUND
        self.state: VehicleState | None = None
        self.now = 0.0
        self._hold: tuple[Vec3, float] = ((0.0, 0.0, 0.0), 0.0)
        self._carrot: Approach | None = None
        self._goal: Vec3 | None = None
        self._yaw = 0.0
        self._phase = ""
        self._ground_since: float | None = None
        self._touchdown: float | None = None
        self._item_phase = ""
        self._item_t0 = 0.0
        self._orbit: dict | None = None

    # ------------------------------------------------------------------ helpers
    def _text(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        self.events.append(("text", text, severity))

    def p(self, name: str) -> float:
        return self.params[name]

    def cruise(self) -> float:
        v = self.speed_override if self.speed_override is not None else self.p("MPC_XY_CRUISE")
        return min(v, self.p("MPC_XY_VEL_MAX"))

    def _step_carrot(self, goal: Vec3, dt: float, v_xy: float | None = None,
                     v_up: float | None = None, v_dn: float | None = None):  # fmt: skip
        if self._carrot is None:
            st = self.state
            self._carrot = Approach(st.position, st.velocity)
        return self._carrot.step(
            goal, dt,
            self.cruise() if v_xy is None else min(v_xy, self.p("MPC_XY_VEL_MAX")),
            self.p("MPC_Z_VEL_MAX_UP") if v_up is None else v_up,
            self.p("MPC_Z_VEL_MAX_DN") if v_dn is None else v_dn,
            self.p("MPC_ACC_HOR"), self.p("MPC_ACC_UP_MAX"), self.p("MPC_ACC_DOWN_MAX"),
        )  # fmt: skip

    def _acc(self) -> Vec3:
        return tuple(self._carrot.a) if self._carrot is not None else (0.0, 0.0, 0.0)

    @property
    def on_ground(self) -> bool:
        st = self.state
        return st is not None and st.position[2] > -GROUND_EPS and abs(st.velocity[2]) < 0.3

    def set_mode(self, mode: str) -> None:
        if mode != self.mode:
            self.mode = mode
            self.events.append(("mode", mode))

    def hold_here(self, mode: str = "hold") -> None:
        """Hold the current position (HOLD; also the fallback of other modes)."""
        st = self.state
        pos = st.position
        if self.on_ground:
            pos = (pos[0], pos[1], 0.0)
        self._hold = (tuple(pos), st.attitude[2])
        self._carrot = None
        self._goal = None
        self._phase = ""
        self.set_mode(mode)

    def hold_at(self, goal: Vec3, yaw: float, speed: float | None = None) -> None:
        """HOLD with a reposition: fly to ``goal`` (DO_REPOSITION), then hold there."""
        st = self.state
        self._hold = (tuple(goal), yaw)
        self._carrot = Approach(st.position, st.velocity)
        self._goal = tuple(goal)
        self._phase = "reposition"
        if speed is not None and speed > 0:
            self.speed_override = speed
        self.set_mode("hold")

    # ------------------------------------------------------------------ commands
    def arm(self) -> None:
        if self.armed:
            return
        self.armed = True
        self._touchdown = None
        self.events.append(("armed", True))
        self._text("Armed by external command")
        if self.mode == "mission" and not self.mission and not self.team_reference:
            self.hold_here()
        elif self.mode not in ("mission", "offboard"):
            self.hold_here(self.mode if self.mode in ("hold", "posctl") else "hold")

    def disarm(self, reason: str = "Disarmed by external command") -> None:
        if not self.armed:
            return
        self.armed = False
        self.events.append(("armed", False))
        self._text(reason)
        st = self.state
        self._hold = ((st.position[0], st.position[1], 0.0), st.attitude[2])
        self._carrot = None
        self._phase = ""
        if self.mode in ("land", "takeoff", "rtl", "orbit"):
            self.set_mode("hold")

    def takeoff(self, altitude: float | None = None) -> str:
        """Climb to ``altitude`` above home (``MIS_TAKEOFF_ALT`` if None); "" if accepted."""
        if not self.armed:
            return "Takeoff denied: disarmed"
        alt = self.p("MIS_TAKEOFF_ALT") if altitude is None else altitude
        st = self.state
        if -st.position[2] >= alt - 0.1:
            self.hold_here()
            self._text("Already higher than takeoff altitude")
            return ""
        self._goal = (st.position[0], st.position[1], -alt)
        self._yaw = st.attitude[2]
        self._carrot = Approach((st.position[0], st.position[1], min(st.position[2], 0.0)),
                                (0.0, 0.0, 0.0))  # fmt: skip
        self._phase = "climb"
        self.set_mode("takeoff")
        self._text(f"Takeoff to {alt:.1f} m")
        return ""

    def land(self, where: Vec3 | None = None) -> None:
        """Land at ``where`` (its horizontal position; None: here)."""
        st = self.state
        xy = (st.position[0], st.position[1]) if where is None else (where[0], where[1])
        self._goal = (xy[0], xy[1], SINK_BELOW_GROUND)
        self._yaw = st.attitude[2]
        self._carrot = Approach(st.position, st.velocity)
        self._phase = "descend" if where is None else "to_land"
        self._ground_since = None
        self.set_mode("land")

    def rtl(self) -> None:
        """Return: climb to at least RTL_RETURN_ALT, fly home, land."""
        st = self.state
        self._carrot = Approach(st.position, st.velocity)
        alt = max(-st.position[2], self.p("RTL_RETURN_ALT"))
        self._goal = (st.position[0], st.position[1], -alt)
        self._yaw = st.attitude[2]
        self._phase = "rtl_climb"
        self.set_mode("rtl")
        self._text(f"RTL: climbing to {alt:.1f} m")

    def orbit(self, centre: Vec3, radius: float, speed: float, yaw_mode: int) -> None:
        st = self.state
        ang = math.atan2(st.position[1] - centre[1], st.position[0] - centre[0])
        self._orbit = {"c": centre, "r": abs(radius), "dir": 1.0 if radius >= 0 else -1.0,
                       "v": speed, "ang": ang, "yaw_mode": yaw_mode}  # fmt: skip
        self._carrot = None
        self.set_mode("orbit")

    def start_mission(self) -> str:
        """Enter MISSION; the refusal text if there is nothing to fly."""
        if not self.mission and not self.team_reference:
            return "Mission rejected: no mission available"
        start = bool(self.mission) and (self.mission_done or self.mode != "mission")
        if start:
            if self.mission_done:
                self.mission_current = 0
                self.events.append(("current", 0))
            self.mission_done = False
            self._item_phase = ""
        self._carrot = None
        self.set_mode("mission")
        if self.team_mission and start:  # (a start while the team flies it changes nothing)
            self.events.append(("team_start", self.mission_current))
        return ""

    def set_mission(self, items: list[MissionItem], current: int = 0) -> None:
        """A new mission (or a new current item) from the mission protocol."""
        new = items is not self.mission
        self.mission = items
        self.mission_current = current if items else 0
        self.mission_done = False
        self._item_phase = ""
        self._carrot = None
        self.events.append(("current", self.mission_current))
        if not items and self.mode == "mission" and not self.team_reference:
            self.hold_here()
        elif new and self.mode == "mission":
            self._text("Mission changed: restarting")
        if self.team_mission and items and self.mode == "mission":
            self.events.append(("team_start", self.mission_current))

    # ------------------------------------------------------------------ step
    def update(self, dt: float, now: float, st: VehicleState, reference: Target) -> Target:
        self.state = st
        self.now = now
        target = self._resolve(dt, st, reference)
        self._landing_detector(st, target)
        self.landed_state = self._landed_state(st, target)
        return target

    def _landed_state(self, st: VehicleState, target: Target) -> int:
        if not self.armed:
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.mode == "takeoff" and self._phase == "climb":
            return M.MAV_LANDED_STATE_TAKEOFF
        landing = self.mode == "land" or self._phase in ("rtl_land", "item_land")
        if landing and self._touchdown is None:
            return M.MAV_LANDED_STATE_LANDING
        if self.on_ground and target.position[2] > -GROUND_EPS:
            return M.MAV_LANDED_STATE_ON_GROUND
        return M.MAV_LANDED_STATE_IN_AIR

    def _landing_detector(self, st: VehicleState, target: Target) -> None:
        landing = self.mode == "land" or self._phase in ("rtl_land", "item_land")
        if not (self.armed and landing):
            self._ground_since = None
            return
        if self._touchdown is None:
            if st.position[2] > -GROUND_EPS and abs(st.velocity[2]) < 0.1:
                if self._ground_since is None:
                    self._ground_since = self.now
                elif self.now - self._ground_since >= TOUCHDOWN_TIME:
                    self._touchdown = self.now
                    self._text("Landing detected")
            else:
                self._ground_since = None
            return
        delay = self.p("COM_DISARM_LAND")
        if delay >= 0 and self.now - self._touchdown >= delay:
            in_mission = self._phase == "item_land"
            self.disarm("Disarmed by landing")
            if in_mission:
                self.finish_item()

    def _descent(self, dt: float, goal: Vec3) -> Target:
        st = self.state
        if self._touchdown is not None:
            pos = (self._goal[0], self._goal[1], 0.0)
            return Target(pos, yaw=self._yaw, source=self.mode)
        alt = -st.position[2]
        a1, a2 = self.p("MPC_LAND_ALT1"), self.p("MPC_LAND_ALT2")
        fast, slow = self.p("MPC_Z_VEL_MAX_DN"), self.p("MPC_LAND_SPEED")
        if alt <= a2 or a1 <= a2:
            v_dn = slow
        elif alt >= a1:
            v_dn = fast
        else:
            v_dn = slow + (fast - slow) * (alt - a2) / (a1 - a2)
        p, v = self._step_carrot(goal, dt, v_dn=max(v_dn, slow))
        if p[2] >= goal[2] - 1e-9:
            v = (v[0], v[1], slow)  # keep pushing down until touchdown
            self._carrot.v[2] = slow
        return Target(p, v, self._acc(), yaw=self._yaw, source=self.mode)

    def _resolve(self, dt: float, st: VehicleState, reference: Target) -> Target:
        mode = self.mode
        if mode == "offboard" and self.offboard_target is not None:
            tg = self.offboard_target(dt)
            if tg is not None:
                return tg
            self.hold_here()
            mode = self.mode
        if mode == "mission":
            if self.mission and not self.team_mission:
                return self._mission_step(dt, st)
            if self.team_reference:
                return reference
        if mode == "takeoff":
            p, v = self._step_carrot(self._goal, dt, v_up=self.p("MPC_TKO_SPEED"))
            if self._carrot.at(self._goal) and abs(st.position[2] - self._goal[2]) < 0.1:
                self._hold = (self._goal, self._yaw)
                self._phase = ""
                self._carrot = None
                self.set_mode("hold")
                self._text("Takeoff complete")
            return Target(p, v, self._acc(), yaw=self._yaw, source="takeoff")
        if mode == "land":
            if self._phase == "to_land":
                goal = (self._goal[0], self._goal[1], st.position[2])
                p, v = self._step_carrot((goal[0], goal[1], self._carrot.p[2]), dt)
                if self._carrot.at((goal[0], goal[1], self._carrot.p[2]), 1e-3):
                    self._phase = "descend"
                return Target(p, v, self._acc(), yaw=self._yaw, source="land")
            return self._descent(dt, self._goal)
        if mode == "rtl":
            return self._rtl_step(dt, st)
        if mode == "orbit" and self._orbit is not None:
            return self._orbit_step(dt, st)
        # hold / posctl (no sticks here) / mission without anything to fly
        (hx, hy, hz), hyaw = self._hold
        if self._phase == "reposition" and self._carrot is not None:
            p, v = self._step_carrot((hx, hy, hz), dt)
            if self._carrot.at((hx, hy, hz)):
                self._phase = ""
                self._carrot = None
            return Target(p, v, self._acc(), yaw=hyaw, source=mode)
        return Target((hx, hy, hz), yaw=hyaw, source=mode)

    def _rtl_step(self, dt: float, st: VehicleState) -> Target:
        ph = self._phase
        if ph == "rtl_climb":
            p, v = self._step_carrot(self._goal, dt)
            if self._carrot.at(self._goal):
                self._goal = (0.0, 0.0, self._goal[2])
                self._phase = "rtl_return"
                self._text("RTL: returning home")
            return Target(p, v, self._acc(), yaw=self._yaw, source="rtl")
        if ph == "rtl_return":
            p, v = self._step_carrot(self._goal, dt)
            if self._carrot.at(self._goal):
                self._goal = (0.0, 0.0, SINK_BELOW_GROUND)
                self._phase = "rtl_land"
                self._ground_since = None
                self._text("RTL: landing at home")
            return Target(p, v, self._acc(), yaw=self._yaw, source="rtl")
        return self._descent(dt, self._goal)

    def _orbit_step(self, dt: float, st: VehicleState) -> Target:
        o = self._orbit
        r, w = o["r"], o["dir"] * o["v"] / max(o["r"], 0.5)
        o["ang"] += w * dt
        c, a = o["c"], o["ang"]
        pos = (c[0] + r * math.cos(a), c[1] + r * math.sin(a), c[2])
        vel = (-r * w * math.sin(a), r * w * math.cos(a), 0.0)
        acc = (-r * w * w * math.cos(a), -r * w * w * math.sin(a), 0.0)
        yaw = math.atan2(c[1] - pos[1], c[0] - pos[0]) if o["yaw_mode"] == 0 else st.attitude[2]
        return Target(pos, vel, acc, yaw, "orbit")

    # ------------------------------------------------------------------ missions
    def item_position(self, it: MissionItem, st: VehicleState) -> Vec3:
        """The local NED goal of a positional item (its horizontal position may be "here")."""
        if it.has_position():
            return to_local(self.home, it.lat, it.lon, it.altitude_amsl(self.home[2]))
        return (st.position[0], st.position[1], self.home[2] - it.altitude_amsl(self.home[2]))

    def finish_item(self) -> None:
        """The current item is done: announce it, move on (or finish the mission)."""
        seq = self.mission_current
        self.events.append(("reached", seq))
        self._item_phase = ""
        self._carrot = self._carrot if self.armed else None
        if seq + 1 < len(self.mission):
            self.mission_current = seq + 1
            self.events.append(("current", seq + 1))
        else:
            self.mission_done = True
            self._text("Mission finished")
            st = self.state
            pos = st.position if not self.on_ground else (st.position[0], st.position[1], 0.0)
            self._hold = (tuple(pos), st.attitude[2])

    def _mission_step(self, dt: float, st: VehicleState) -> Target:
        if self.mission_done or not self.armed:
            (hx, hy, hz), hyaw = self._hold
            if not self.mission_done and not self.armed:
                hz = 0.0
            return Target((hx, hy, hz), yaw=hyaw, source="mission")
        for _ in range(len(self.mission) + 1):  # do-items complete at once
            it = self.mission[self.mission_current]
            if it.command != M.MAV_CMD_DO_CHANGE_SPEED:
                break
            if it.param2 > 0:
                self.speed_override = it.param2
            elif it.param2 == -2:
                self.speed_override = None
            self.finish_item()
            if self.mission_done:
                return self._mission_step(dt, st)
        cmd = it.command
        if self._item_phase == "":
            self._item_phase = "go"
            self._item_t0 = self.now
            if self._carrot is None:
                self._carrot = Approach(st.position, st.velocity)
            self._yaw = st.attitude[2]
            if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                alt = max(-st.position[2], self.p("RTL_RETURN_ALT"))
                self._goal = (st.position[0], st.position[1], -alt)
                self._phase = "rtl_climb"
            elif cmd == M.MAV_CMD_NAV_TAKEOFF:
                goal = self.item_position(it, st)
                self._goal = (st.position[0], st.position[1], goal[2])
            elif cmd == M.MAV_CMD_NAV_LAND:
                goal = self.item_position(it, st)
                self._goal = (goal[0], goal[1], st.position[2])
            else:
                self._goal = self.item_position(it, st)
                if self.on_ground:  # PX4 takes off first when a mission starts on the ground
                    self._item_phase = "liftoff"
            if math.isfinite(it.param4) and cmd in (M.MAV_CMD_NAV_WAYPOINT,):
                self._yaw = math.radians(it.param4)
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            tg = self._rtl_step(dt, st)
            return Target(tg.position, tg.velocity, tg.acceleration, tg.yaw, "mission")
        if self._item_phase == "liftoff":
            alt = max(self.p("MIS_TAKEOFF_ALT"), 1.0)
            climb = (st.position[0], st.position[1], -alt)
            p, v = self._step_carrot(climb, dt, v_up=self.p("MPC_TKO_SPEED"))
            if self._carrot.at(climb) and abs(st.position[2] - climb[2]) < 0.3:
                self._item_phase = "go"
            return Target(p, v, self._acc(), yaw=self._yaw, source="mission")
        if cmd == M.MAV_CMD_NAV_LAND:
            if self._item_phase == "go":
                p, v = self._step_carrot(self._goal, dt)
                if self._carrot.at(self._goal):
                    self._item_phase = "descend"
                    self._phase = "item_land"
                    self._ground_since = None
                    self._goal = (self._goal[0], self._goal[1], SINK_BELOW_GROUND)
                return Target(p, v, self._acc(), yaw=self._yaw, source="mission")
            tg = self._descent(dt, self._goal)
            return Target(tg.position, tg.velocity, tg.acceleration, tg.yaw, "mission")
        v_up = self.p("MPC_TKO_SPEED") if cmd == M.MAV_CMD_NAV_TAKEOFF else None
        p, v = self._step_carrot(self._goal, dt, v_up=v_up)
        if self._item_phase == "go":
            radius = it.param2 if cmd == M.MAV_CMD_NAV_WAYPOINT and it.param2 > 0 else None
            radius = self.p("NAV_ACC_RAD") if radius is None else radius
            if cmd == M.MAV_CMD_NAV_TAKEOFF:
                radius = math.inf
            horiz = math.hypot(st.position[0] - self._goal[0], st.position[1] - self._goal[1])
            vert = abs(st.position[2] - self._goal[2])
            if horiz <= radius and vert <= self.p("NAV_MC_ALT_RAD"):
                self._item_phase = "wait"
                self._item_t0 = self.now
        if self._item_phase == "wait":
            wait = it.param1 if cmd in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME) else 0
            if cmd == M.MAV_CMD_NAV_LOITER_UNLIM:
                wait = math.inf
            if self.now - self._item_t0 >= wait:
                self.finish_item()
        return Target(p, v, self._acc(), yaw=self._yaw, source="mission")
