"""Desired trajectories of Chapter 10 with analytic first and second derivatives.

The reference input (10.4) needs ``eta_d``, ``d eta_d/dt`` and ``d^2 eta_d/dt^2`` (docs/ch10-cooperative.md §2.2),
so every trajectory here is a small immutable object whose call ``traj(t)`` returns the triple
``(p, v, a)`` of arrays of shape ``(dim,)``.  Transitions between tasks use the quintic
``sigma`` blend of docs/ch10-cooperative.md §3 (C^2), which is also used for the log-ramp of beta (§3.1).

Everything is a pure function of ``t`` (a float computed from an integer tick), so every
replica evaluates the same bits (docs/ch10-cooperative.md §4.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]


def smoothstep5(u: float) -> tuple[float, float, float]:
    """``sigma(u) = 10u^3 - 15u^4 + 6u^5`` on [0, 1], clamped outside; returns (s, s', s'')."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    u2 = u * u
    s = u2 * u * (10.0 - 15.0 * u + 6.0 * u2)
    ds = 30.0 * u2 * (1.0 - 2.0 * u + u2)
    dds = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2)
    return s, ds, dds


class Trajectory:
    """Base class: ``traj(t) -> (p, v, a)``; ``dim`` is 2 or 3."""

    dim: int

    def __call__(self, t: float) -> Triple:  # pragma: no cover - interface
        raise NotImplementedError


def _vec(x, dim: int) -> np.ndarray:
    a = np.zeros(dim)
    x = np.asarray(x, dtype=float).ravel()
    a[: min(dim, x.size)] = x[:dim]
    return a


@dataclass(frozen=True, eq=False)
class Hold(Trajectory):
    """A fixed point ``p`` (zero velocity and acceleration)."""

    point: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "dim", int(np.asarray(self.point).size))
        object.__setattr__(self, "_z", np.zeros(self.dim))

    def __call__(self, t: float) -> Triple:
        return self.point, self._z, self._z


@dataclass(frozen=True, eq=False)
class Line(Trajectory):
    """``p(t) = origin + velocity (t - t0)``: the straight path of §10.3.1."""

    origin: np.ndarray
    velocity: np.ndarray
    t0: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "dim", int(np.asarray(self.origin).size))
        object.__setattr__(self, "_z", np.zeros(self.dim))

    def __call__(self, t: float) -> Triple:
        return self.origin + self.velocity * (t - self.t0), self.velocity, self._z


@dataclass(frozen=True, eq=False)
class Sinusoid(Trajectory):
    """``p(t) = origin + velocity t + amplitude sin(2 pi t / period + phase)`` (§10.3.2).

    ``velocity`` is the mean motion (1 m/s along x in the chapter) and ``amplitude`` the
    vector of the oscillation (8 m along y by default in the spec).
    """

    origin: np.ndarray
    velocity: np.ndarray
    amplitude: np.ndarray
    period: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "dim", int(np.asarray(self.origin).size))
        object.__setattr__(self, "_w", 2.0 * math.pi / self.period)

    def __call__(self, t: float) -> Triple:
        w = self._w
        arg = w * t + self.phase
        s, c = math.sin(arg), math.cos(arg)
        A = self.amplitude
        return (
            self.origin + self.velocity * t + A * s,
            self.velocity + A * (w * c),
            A * (-w * w * s),
        )


@dataclass(frozen=True, eq=False)
class Circle(Trajectory):
    """A horizontal circle of ``radius`` about ``center`` with the given period and phase."""

    center: np.ndarray
    radius: float
    period: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "dim", int(np.asarray(self.center).size))
        object.__setattr__(self, "_w", 2.0 * math.pi / self.period)

    def __call__(self, t: float) -> Triple:
        w, R = self._w, self.radius
        arg = w * t + self.phase
        s, c = math.sin(arg), math.cos(arg)
        p = self.center.copy()
        v = np.zeros(self.dim)
        a = np.zeros(self.dim)
        p[0] += R * c
        p[1] += R * s
        v[0], v[1] = -R * w * s, R * w * c
        a[0], a[1] = -R * w * w * c, -R * w * w * s
        return p, v, a


@dataclass(frozen=True, eq=False)
class Waypoints(Trajectory):
    """Stop-and-go through ``points`` (k, dim): each leg follows the quintic sigma, C^2.

    Leg ``i`` lasts ``|w_{i+1} - w_i| / speed * 15/8`` so that the peak speed is ``speed``
    (the peak of sigma' is 15/8); the last point is held afterwards.
    """

    points: np.ndarray
    speed: float
    t0: float = 0.0

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=float)
        object.__setattr__(self, "dim", int(pts.shape[1]))
        lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        durations = np.maximum(lengths / self.speed * 1.875, 1e-9)
        starts = self.t0 + np.concatenate([[0.0], np.cumsum(durations)])
        object.__setattr__(self, "_pts", pts)
        object.__setattr__(self, "_dur", durations)
        object.__setattr__(self, "_starts", starts)
        object.__setattr__(self, "_z", np.zeros(self.dim))

    def __call__(self, t: float) -> Triple:
        pts, starts = self._pts, self._starts
        if t <= starts[0]:
            return pts[0], self._z, self._z
        if t >= starts[-1]:
            return pts[-1], self._z, self._z
        i = int(np.searchsorted(starts, t, side="right")) - 1
        T = self._dur[i]
        s, ds, dds = smoothstep5((t - starts[i]) / T)
        d = pts[i + 1] - pts[i]
        return pts[i] + s * d, (ds / T) * d, (dds / (T * T)) * d


#: peak of ``sigma''`` on [0, 1] (at ``u = (3 - sqrt 3) / 6``): a leg of length ``L`` and duration
#: ``T`` peaks at ``10 / sqrt(3) L / T^2``
SIGMA_ACC_PEAK = 10.0 / math.sqrt(3.0)


@dataclass(frozen=True, eq=False)
class WaypointRoute(Trajectory):
    """Stop-and-go through ``points`` (k, dim) with a hold at each point, C^2 (docs/mavlink.md, team missions).

    Leg ``j`` (from point ``j - 1`` to point ``j``) follows the quintic sigma at a peak speed
    of ``speeds[j]`` and, with ``accel``, a peak acceleration of at most ``accel``: its duration
    is ``max(15/8 L / v, sqrt(10/sqrt(3) L / a))``; then point ``j`` is held for ``holds[j]``
    seconds.  The route starts at ``t0`` (point 0, after ``holds[0]``) and holds the last point.
    """

    points: np.ndarray
    holds: tuple[float, ...]
    speeds: tuple[float, ...]
    accel: float | None = None
    t0: float = 0.0

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=float)
        k = pts.shape[0]
        if len(self.holds) != k or len(self.speeds) != k:
            raise ValueError("a route needs one hold and one speed per point")
        # segments: (start time, from point, to point, duration); a hold has from == to
        starts, frm, to, dur, times = [], [], [], [], []
        t = float(self.t0)
        for j in range(k):
            if j > 0:
                L = float(np.linalg.norm(pts[j] - pts[j - 1]))
                if L > 0.0:
                    T = L / float(self.speeds[j]) * 1.875
                    if self.accel is not None and self.accel > 0.0:
                        T = max(T, math.sqrt(SIGMA_ACC_PEAK * L / float(self.accel)))
                    starts.append(t)
                    frm.append(j - 1)
                    to.append(j)
                    dur.append(T)
                    t += T
            arrive = t
            if self.holds[j] > 0.0:
                starts.append(t)
                frm.append(j)
                to.append(j)
                dur.append(float(self.holds[j]))
                t += float(self.holds[j])
            times.append((arrive, t))
        object.__setattr__(self, "dim", int(pts.shape[1]))
        object.__setattr__(self, "_pts", pts)
        object.__setattr__(self, "_times", times)
        object.__setattr__(self, "_starts", np.array(starts + [t]))
        object.__setattr__(self, "_seg", list(zip(frm, to, dur, strict=True)))
        object.__setattr__(self, "_z", np.zeros(pts.shape[1]))

    def arrival(self, j: int) -> tuple[float, float]:
        """When the route reaches point ``j`` and when its hold there ends [s]."""
        return self._times[j]

    @property
    def end(self) -> float:
        return float(self._starts[-1])

    def __call__(self, t: float) -> Triple:
        pts, starts = self._pts, self._starts
        if not self._seg or t <= starts[0]:
            return pts[0], self._z, self._z
        if t >= starts[-1]:
            return pts[-1], self._z, self._z
        i = int(np.searchsorted(starts, t, side="right")) - 1
        a, b, T = self._seg[i]
        if a == b:
            return pts[b], self._z, self._z
        s, ds, dds = smoothstep5((t - starts[i]) / T)
        d = pts[b] - pts[a]
        return pts[a] + s * d, (ds / T) * d, (dds / (T * T)) * d


@dataclass(frozen=True, eq=False)
class LawnMower(Trajectory):
    """Boustrophedon survey: legs of ``leg_length`` along x joined by semicircles (C^1).

    Starts at ``origin`` heading +x at constant ``speed``; after each leg it turns through a
    semicircle of diameter ``lane_spacing`` toward +y (or -y with ``side = -1``).  After
    ``legs`` legs the end point is held.  The acceleration jumps at leg/turn joints (C^1),
    which the reference oscillator (10.1) filters (docs/ch10-cooperative.md §2.2 asks for at least C^1).
    """

    origin: np.ndarray
    leg_length: float
    lane_spacing: float
    speed: float
    legs: int
    side: float = 1.0
    t0: float = 0.0

    def __post_init__(self) -> None:
        dim = int(np.asarray(self.origin).size)
        object.__setattr__(self, "dim", dim)
        r = 0.5 * self.lane_spacing
        object.__setattr__(self, "_r", r)
        object.__setattr__(self, "_Tleg", self.leg_length / self.speed)
        object.__setattr__(self, "_Tturn", math.pi * r / self.speed)
        object.__setattr__(self, "_z", np.zeros(dim))

    def _end(self) -> float:
        return self.t0 + self.legs * self._Tleg + (self.legs - 1) * self._Tturn

    def __call__(self, t: float) -> Triple:
        dim, v, r = self.dim, self.speed, self._r
        Tl, Tt = self._Tleg, self._Tturn
        tau = min(max(t - self.t0, 0.0), self._end() - self.t0)
        cycle = Tl + Tt
        i = int(tau // cycle)
        if i >= self.legs:
            i = self.legs - 1
        s = tau - i * cycle
        direction = 1.0 if i % 2 == 0 else -1.0
        y0 = i * self.lane_spacing * self.side
        x_start = 0.0 if i % 2 == 0 else self.leg_length
        p = np.zeros(dim)
        vel = np.zeros(dim)
        acc = np.zeros(dim)
        moving = self.t0 <= t <= self._end()
        if s <= Tl or i == self.legs - 1:
            s = min(s, Tl)
            p[0] = x_start + direction * v * s
            p[1] = y0
            if moving:
                vel[0] = direction * v
        else:
            # semicircle about (x_end, y0 + side r), from angle -90 deg (relative) round
            th = (s - Tl) * v / r
            x_end = x_start + direction * self.leg_length
            p[0] = x_end + direction * r * math.sin(th)
            p[1] = y0 + self.side * r * (1.0 - math.cos(th))
            vel[0] = direction * v * math.cos(th)
            vel[1] = self.side * v * math.sin(th)
            acc[0] = -direction * v * v / r * math.sin(th)
            acc[1] = self.side * v * v / r * math.cos(th)
        return self.origin + p, vel, acc


@dataclass(frozen=True, eq=False)
class Offset(Trajectory):
    """``base(t) + offset``: a formation slot or a per-vehicle survey lane."""

    base: Trajectory
    offset: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "dim", self.base.dim)

    def __call__(self, t: float) -> Triple:
        p, v, a = self.base(t)
        return p + self.offset, v, a


@dataclass(frozen=True, eq=False)
class Blend(Trajectory):
    """C^2 transition from ``old`` to ``new`` over ``[t_start, t_start + duration]`` (docs/ch10-cooperative.md §3).

    ``eta_d = (1 - sigma) p + sigma q`` with ``u = (t - t_start) / duration``; derivatives by the
    product rule (``sigma`` has zero first and second derivative at both ends).
    """

    old: Trajectory
    new: Trajectory
    t_start: float
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "dim", self.new.dim)

    def __call__(self, t: float) -> Triple:
        if self.duration <= 0.0 or t >= self.t_start + self.duration:
            return self.new(t)
        if t <= self.t_start:
            return self.old(t)
        T = self.duration
        s, ds, dds = smoothstep5((t - self.t_start) / T)
        ds /= T
        dds /= T * T
        p, v, a = self.old(t)
        q, w, b = self.new(t)
        dq = q - p
        dv = w - v
        return p + s * dq, v + s * dv + ds * dq, a + s * (b - a) + 2.0 * ds * dv + dds * dq

    def settled(self, t: float) -> bool:
        return t >= self.t_start + self.duration


def log_ramp(t: float, start: float, duration: float, v0: float, v1: float) -> float:
    """``ln b(t) = ln v0 + (ln v1 - ln v0) sigma((t - start)/duration)`` (docs/ch10-cooperative.md §3.1 Task 2).

    A *step* in beta launches references at about 31 m/s (docs/ch10-cooperative.md §3.1); the log ramp does not.
    Non-positive values fall back to a linear sigma ramp.
    """
    if duration <= 0.0 or t >= start + duration:
        return v1
    if t <= start:
        return v0
    s = smoothstep5((t - start) / duration)[0]
    if v0 > 0.0 and v1 > 0.0:
        return math.exp(math.log(v0) + (math.log(v1) - math.log(v0)) * s)
    return v0 + (v1 - v0) * s


__all__ = [
    "Blend",
    "Circle",
    "Hold",
    "LawnMower",
    "Line",
    "Offset",
    "Sinusoid",
    "Trajectory",
    "WaypointRoute",
    "Waypoints",
    "log_ramp",
    "smoothstep5",
]
