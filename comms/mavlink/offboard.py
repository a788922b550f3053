"""Offboard setpoints: parsing SET_POSITION_TARGET_* / SET_ATTITUDE_TARGET, and what to fly.

:func:`parse_local`, :func:`parse_global` and :func:`parse_attitude` turn one message into a
:class:`Setpoint` in the local NED frame, or a refusal reason (a string): NaN or infinite values
in a used field, values outside the :class:`Envelope`, unsupported frames or masks.  Frames:

- ``SET_POSITION_TARGET_LOCAL_NED``: ``LOCAL_NED``; ``LOCAL_OFFSET_NED`` (position offset from
  the vehicle); ``BODY_NED`` and ``BODY_FRD`` (velocity and acceleration in the yaw-rotated
  frame, as PX4 reads them; a position there is an offset in that frame); ``BODY_OFFSET_NED``
  the same;
- ``SET_POSITION_TARGET_GLOBAL_INT``: ``GLOBAL_INT`` / ``GLOBAL`` (altitude AMSL) and
  ``GLOBAL_RELATIVE_ALT_INT`` / ``GLOBAL_RELATIVE_ALT`` (above home); terrain frames refused;
- ``SET_ATTITUDE_TARGET``: attitude + thrust, or body rates + thrust (the attitude is then
  integrated from the rates by the Euler kinematics (3.5)); flown as the acceleration the
  attitude and thrust produce (3.4), (3.8).

:class:`OffboardTracker` holds the last setpoint and integrates the "carrot" (the position
target moves with a commanded velocity, the velocity with a commanded acceleration), capping
horizontal velocity at ``MPC_XY_VEL_MAX`` and vertical at ``MPC_Z_VEL_MAX_UP/DN`` before the
controller sees it; a velocity-only setpoint is reached at ``MPC_ACC_HOR`` (``MPC_ACC_UP_MAX``
vertically), so that the position loop following the carrot does not overshoot the speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from refswarm.comms.mavlink.geodesy import to_local
from refswarm.comms.mavlink.protocol import (
    ATT_IGNORE_ATTITUDE,
    ATT_IGNORE_PITCH_RATE,
    ATT_IGNORE_ROLL_RATE,
    ATT_IGNORE_THRUST,
    ATT_IGNORE_YAW_RATE,
    FORCE_SETPOINT,
    IGNORE_YAW,
    IGNORE_YAW_RATE,
    mavlink,
)

Vec3 = tuple[float, float, float]

M = mavlink
LOCAL_FRAMES = {M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_BODY_FRD}  # fmt: skip
BODY_FRAMES = {M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_BODY_FRD}
GLOBAL_AMSL = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT}
GLOBAL_RELATIVE = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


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


@dataclass
class Setpoint:
    """One accepted external setpoint in local NED (per-axis use flags)."""

    kind: str  # "local", "attitude" or "rates"
    pos: list[float]
    vel: list[float]
    acc: list[float]
    use_p: list[bool]
    use_v: list[bool]
    use_a: list[bool]
    yaw: float | None
    yaw_rate: float | None
    rates: Vec3 = (0.0, 0.0, 0.0)
    thrust: float = 0.5
    attitude: Vec3 | None = None

    @property
    def key(self) -> tuple:
        return (self.kind, tuple(self.use_p), tuple(self.use_v), tuple(self.use_a))


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


def _norm(v) -> float:
    return math.sqrt(sum(c * c for c in v))


def _rotate_yaw(v, yaw: float) -> list[float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]


def _masked(mask: int, pos, vel, acc, yaw, yaw_rate):
    use_p = [not mask & (1 << k) for k in range(3)]
    use_v = [not mask & (8 << k) for k in range(3)]
    use_a = [not mask & (64 << k) for k in range(3)]
    yaw_v = None if mask & IGNORE_YAW else float(yaw)
    rate_v = None if (mask & IGNORE_YAW_RATE or yaw_v is not None) else float(yaw_rate)
    return use_p, use_v, use_a, yaw_v, rate_v


def _check(env: Envelope, pos, vel, acc, use_p, use_v, use_a, yaw, yaw_rate) -> str | None:
    used = [p for p, u in zip(pos, use_p, strict=True) if u]
    used += [v for v, u in zip(vel, use_v, strict=True) if u]
    used += [a for a, u in zip(acc, use_a, strict=True) if u]
    used += [x for x in (yaw, yaw_rate) if x is not None]
    if not (any(use_p) or any(use_v) or any(use_a)):
        return "type_mask ignores position, velocity and acceleration"
    if not _finite(*used):
        return "NaN or infinite value"
    if use_p[0] and use_p[1] and math.hypot(pos[0], pos[1]) > env.max_distance:
        return "position beyond the envelope"
    if use_p[2] and not (-env.max_altitude <= pos[2] <= env.max_below_home):
        return "altitude outside the envelope"
    if _norm([v for v, u in zip(vel, use_v, strict=True) if u]) > env.max_speed:
        return "velocity beyond the envelope"
    if _norm([a for a, u in zip(acc, use_a, strict=True) if u]) > env.max_acceleration:
        return "acceleration beyond the envelope"
    if yaw_rate is not None and abs(yaw_rate) > env.max_yaw_rate:
        return "yaw rate beyond the envelope"
    return None


def parse_local(msg, env: Envelope, position: Vec3, yaw: float) -> Setpoint | str:
    """SET_POSITION_TARGET_LOCAL_NED at the vehicle's ``position`` and ``yaw``."""
    mask = int(msg.type_mask)
    frame = int(msg.coordinate_frame)
    if frame not in LOCAL_FRAMES:
        return f"frame {frame} unsupported"
    if mask & FORCE_SETPOINT:
        return "force setpoints unsupported"
    pos = [msg.x, msg.y, msg.z]
    vel = [msg.vx, msg.vy, msg.vz]
    acc = [msg.afx, msg.afy, msg.afz]
    use_p, use_v, use_a, yaw_v, rate_v = _masked(mask, pos, vel, acc, msg.yaw, msg.yaw_rate)
    if any(use_p) and not all(use_p):
        return "position needs x, y and z"
    if frame in BODY_FRAMES:
        pos, vel, acc = _rotate_yaw(pos, yaw), _rotate_yaw(vel, yaw), _rotate_yaw(acc, yaw)
        if yaw_v is not None and frame != M.MAV_FRAME_BODY_NED:
            yaw_v = yaw + yaw_v  # FRD / offset frames: yaw relative to the current heading
    if frame != M.MAV_FRAME_LOCAL_NED and all(use_p):
        pos = [position[k] + pos[k] for k in range(3)]
    why = _check(env, pos, vel, acc, use_p, use_v, use_a, yaw_v, rate_v)
    if why is not None:
        return why
    return Setpoint("local", pos, vel, acc, use_p, use_v, use_a, yaw_v, rate_v)


def parse_global(msg, env: Envelope, home) -> Setpoint | str:
    """SET_POSITION_TARGET_GLOBAL_INT (latitude/longitude in 1e-7 degrees)."""
    mask = int(msg.type_mask)
    frame = int(msg.coordinate_frame)
    if frame not in GLOBAL_AMSL | GLOBAL_RELATIVE:
        return f"frame {frame} unsupported"
    if mask & FORCE_SETPOINT:
        return "force setpoints unsupported"
    vel = [msg.vx, msg.vy, msg.vz]
    acc = [msg.afx, msg.afy, msg.afz]
    use_p, use_v, use_a, yaw_v, rate_v = _masked(mask, (0,) * 3, vel, acc, msg.yaw, msg.yaw_rate)
    pos = [0.0, 0.0, 0.0]
    if any(use_p):
        if not all(use_p):
            return "position needs latitude, longitude and altitude"
        if not _finite(msg.alt):
            return "NaN or infinite value"
        alt = msg.alt + (home[2] if frame in GLOBAL_RELATIVE else 0.0)
        pos = list(to_local(home, msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt))
    why = _check(env, pos, vel, acc, use_p, use_v, use_a, yaw_v, rate_v)
    if why is not None:
        return why
    return Setpoint("local", pos, vel, acc, use_p, use_v, use_a, yaw_v, rate_v)


def quat_to_euler(q) -> Vec3:
    """Z-Y-X Euler angles (3.2) of a unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """The unit quaternion ``(w, x, y, z)`` of Z-Y-X Euler angles."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)  # fmt: skip


def thrust_acceleration(roll: float, pitch: float, yaw: float, specific: float, g: float):
    """NED acceleration of a rigid body with specific thrust ``specific`` along body -z."""
    sf, cf = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    sp, cp = math.sin(yaw), math.cos(yaw)
    # third column of the body-to-NED rotation J_1 (3.4), times -specific, plus gravity
    bz = (cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct)
    return (-specific * bz[0], -specific * bz[1], g - specific * bz[2])


def parse_attitude(msg, env: Envelope, hover_thrust: float) -> Setpoint | str:
    """SET_ATTITUDE_TARGET: attitude + thrust, or body rates + thrust."""
    mask = int(msg.type_mask)
    rate_bits = ATT_IGNORE_ROLL_RATE | ATT_IGNORE_PITCH_RATE | ATT_IGNORE_YAW_RATE
    thrust = hover_thrust if mask & ATT_IGNORE_THRUST else float(msg.thrust)
    if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
        return "thrust not in [0, 1]"
    no = [False, False, False]
    if mask & ATT_IGNORE_ATTITUDE:
        if mask & rate_bits == rate_bits:
            return "type_mask ignores attitude and rates"
        rates = tuple(
            0.0 if mask & bit else float(v)
            for bit, v in (
                (1, msg.body_roll_rate),
                (2, msg.body_pitch_rate),
                (4, msg.body_yaw_rate),
            )
        )
        if not _finite(*rates) or max(abs(r) for r in rates) > env.max_yaw_rate:
            return "body rates not finite or beyond the envelope"
        return Setpoint("rates", [0.0] * 3, [0.0] * 3, [0.0] * 3, no, list(no), [True] * 3,
                        None, None, rates, thrust)  # fmt: skip
    q = [float(c) for c in msg.q]
    if not _finite(*q) or abs(_norm(q) - 1.0) > 0.05:
        return "attitude quaternion not finite or not unit"
    att = quat_to_euler([c / _norm(q) for c in q])
    return Setpoint("attitude", [0.0] * 3, [0.0] * 3, [0.0] * 3, no, list(no), [True] * 3,
                    att[2], None, (0.0, 0.0, 0.0), thrust, att)  # fmt: skip


class OffboardTracker:
    """The last accepted setpoint and the carrot it drives (module docstring).

    ``limits()`` returns ``(v_xy, v_up, v_dn)`` [m/s] at the time of the call (parameters
    may change in flight); ``g`` and ``hover_thrust`` turn attitude/thrust into acceleration.
    """

    def __init__(self, limits, g: float = 9.81, hover_thrust: float = 0.5,
                 max_acceleration: float = 15.0) -> None:  # fmt: skip
        self.limits = limits
        self.g = g
        self.hover_thrust = hover_thrust
        self.max_acceleration = max_acceleration
        self.setpoint: Setpoint | None = None
        self.p = [0.0, 0.0, 0.0]
        self.v = [0.0, 0.0, 0.0]
        self.yaw = 0.0
        self.att = [0.0, 0.0, 0.0]
        self._key: tuple | None = None

    def reset(self, position: Vec3, velocity: Vec3, attitude: Vec3) -> None:
        """Start the carrot at the vehicle's state."""
        self.p = list(position)
        self.v = list(velocity)
        self.yaw = attitude[2]
        self.att = list(attitude)

    def accept(self, sp: Setpoint, active: bool, state) -> None:
        """Store ``sp``; a change of kind or axis use in OFFBOARD restarts the carrot."""
        if self._key != sp.key and active:
            self.reset(state.position, state.velocity, state.attitude)
        self._key = sp.key
        self.setpoint = sp

    def _cap(self, v: list[float]) -> list[float]:
        v_xy, v_up, v_dn = self.limits()[:3]
        h = math.hypot(v[0], v[1])
        if h > v_xy:
            v = [v[0] * v_xy / h, v[1] * v_xy / h, v[2]]
        return [v[0], v[1], max(-v_up, min(v_dn, v[2]))]

    def _ramp(self, want: list[float], free: list[bool], dt: float) -> list[float]:
        """Move the carrot's velocity toward ``want`` on the ``free`` axes (velocity-only
        setpoints) at no more than ``MPC_ACC_HOR`` horizontally, ``MPC_ACC_UP_MAX`` up/down."""
        a_xy, a_z = self.limits()[3:]
        cv = self.v
        before = list(cv)
        ex = want[0] - cv[0] if free[0] else 0.0
        ey = want[1] - cv[1] if free[1] else 0.0
        e = math.hypot(ex, ey)
        k = min(1.0, a_xy * dt / e) if e > 0 else 0.0
        cv[0] += ex * k
        cv[1] += ey * k
        if free[2]:
            dz = want[2] - cv[2]
            cv[2] += max(-a_z * dt, min(a_z * dt, dz))
        # the ramp's acceleration, fed forward to the position loop
        return [(cv[k] - before[k]) / dt if dt > 0 else 0.0 for k in range(3)]

    def target(self, dt: float, position: Vec3 | None = None):
        """``(position, velocity, acceleration, yaw)`` to fly for the next ``dt``.

        On a horizontal axis with a velocity-only setpoint the position target is the
        vehicle's own ``position`` (when given): velocity is controlled, position is not, as in
        PX4 (holding a drifting carrot would make the vehicle overshoot the speed to catch up).
        Vertically the carrot integrates (the inner loop tracks altitude itself, (3.15)).
        """
        sp = self.setpoint
        if sp.kind == "rates":
            r, p, y = self.att
            wx, wy, wz = sp.rates
            sf, cf, tt, ct = math.sin(r), math.cos(r), math.tan(p), math.cos(p)
            # Euler kinematics J_2 (3.5), kept away from the singularity
            r += (wx + (wy * sf + wz * cf) * tt) * dt
            p += (wy * cf - wz * sf) * dt
            y += (wy * sf + wz * cf) / max(ct, 0.2) * dt
            lim = math.radians(60.0)
            self.att = [max(-lim, min(lim, r)), max(-lim, min(lim, p)), y]
            self.yaw = y
        elif sp.kind == "attitude":
            self.att = list(sp.attitude)
            self.yaw = sp.attitude[2]
        if sp.kind in ("rates", "attitude"):
            specific = sp.thrust / self.hover_thrust * self.g
            acc = list(thrust_acceleration(*self.att, specific, self.g))
            n = _norm(acc)
            if n > self.max_acceleration:
                acc = [a * self.max_acceleration / n for a in acc]
            self.v = self._cap([self.v[k] + acc[k] * dt for k in range(3)])
            self.p = [self.p[k] + self.v[k] * dt for k in range(3)]
            return tuple(self.p), tuple(self.v), tuple(acc), self.yaw
        cp, cv = self.p, self.v
        acc = [0.0, 0.0, 0.0]
        free = [sp.use_v[k] and not sp.use_p[k] for k in range(3)]
        want = self._cap([sp.vel[k] if free[k] else 0.0 for k in range(3)])
        ramp = self._ramp(want, free, dt)
        for k in range(3):
            a = sp.acc[k] if sp.use_a[k] else ramp[k]
            acc[k] = a
            if sp.use_p[k]:
                cv[k] = sp.vel[k] if sp.use_v[k] else 0.0
            elif free[k]:
                pass
            elif sp.use_a[k]:
                cv[k] += a * dt
            else:
                cv[k] = 0.0
        cv[:] = self._cap(cv)
        for k in range(3):
            if sp.use_p[k]:
                cp[k] = sp.pos[k]
            elif free[k] and k < 2 and position is not None:
                cp[k] = position[k] + cv[k] * dt
            else:
                cp[k] += cv[k] * dt
        if sp.yaw is not None:
            self.yaw = sp.yaw
        elif sp.yaw_rate is not None:
            self.yaw += sp.yaw_rate * dt
        return tuple(cp), tuple(cv), tuple(acc), self.yaw
