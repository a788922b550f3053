"""The desired trajectories of :mod:`refswarm.dynamics.trajectories`, compiled over flat arrays.

A mission state's trajectories (one object per vehicle, shared objects, composites such as
``Blend(old, new)`` and ``Offset(base)``) are encoded once, by :func:`encode`, into a *program*:
a table of nodes in post-order (children first) with an integer row per node
``[code, offset into the float parameters, child a, child b]`` and one float array of
parameters; each vehicle names its root node.  :func:`eval_nodes` evaluates every node at one
time into ``out[node] = (p, v, a)`` in one compiled pass, each node once however many vehicles
share it.  The arithmetic repeats the Python classes operation by operation (same operands,
same order), and ``sin``, ``cos``, ``exp`` and ``log`` are the C library's, as Python's
``math`` module's are, so the two agree to the last bit in practice; the tests assert 1e-12
(``tests/dynamics/test_trajectory_kernel.py``), and only the compiled form drives a replica.

A trajectory type without an encoder (a user's own subclass) becomes an ``EXTERNAL`` node:
the replica evaluates it in Python and hands its triple to the kernel (``ext``).
"""

from __future__ import annotations

import math

import numpy as np

from refswarm.dynamics.compiled import kernel
from refswarm.dynamics.trajectories import (
    Blend,
    Circle,
    Hold,
    LawnMower,
    Line,
    Offset,
    Sinusoid,
    Trajectory,
    Waypoints,
)

HOLD, LINE, SINUSOID, CIRCLE, WAYPOINTS, LAWNMOWER, OFFSET, BLEND, EXTERNAL = range(9)
#: integers per node in the node table
NODE_INTS = 4


@kernel
def smoothstep5_k(u):  # pragma: no cover - compiled
    """:func:`refswarm.dynamics.trajectories.smoothstep5`, compiled (same operations)."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    u2 = u * u
    s = u2 * u * (10.0 - 15.0 * u + 6.0 * u2)
    ds = 30.0 * u2 * (1.0 - 2.0 * u + u2)
    dds = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2)
    return s, ds, dds


@kernel
def log_ramp_k(t, start, duration, v0, v1):  # pragma: no cover - compiled
    """:func:`refswarm.dynamics.trajectories.log_ramp`, compiled (same operations)."""
    if duration <= 0.0 or t >= start + duration:
        return v1
    if t <= start:
        return v0
    s = smoothstep5_k((t - start) / duration)[0]
    if v0 > 0.0 and v1 > 0.0:
        return math.exp(math.log(v0) + (math.log(v1) - math.log(v0)) * s)
    return v0 + (v1 - v0) * s


@kernel
def _lawnmower(t, q, o, d, out):  # pragma: no cover - compiled
    """:class:`LawnMower` at ``t``; parameters ``q[o:]``: origin (d), leg_length,
    lane_spacing, speed, legs, side, t0, r, Tleg, Tturn, end."""
    b = o + d
    leg_length = q[b]
    lane_spacing = q[b + 1]
    v = q[b + 2]
    legs = int(q[b + 3])
    side = q[b + 4]
    t0 = q[b + 5]
    r = q[b + 6]
    Tl = q[b + 7]
    Tt = q[b + 8]
    end = q[b + 9]
    tau = min(max(t - t0, 0.0), end - t0)
    cycle = Tl + Tt
    i = int(tau // cycle)
    if i >= legs:
        i = legs - 1
    s = tau - i * cycle
    direction = 1.0 if i % 2 == 0 else -1.0
    y0 = i * lane_spacing * side
    x_start = 0.0 if i % 2 == 0 else leg_length
    for k in range(d):
        out[0, k] = 0.0
        out[1, k] = 0.0
        out[2, k] = 0.0
    moving = t0 <= t <= end
    if s <= Tl or i == legs - 1:
        s = min(s, Tl)
        out[0, 0] = x_start + direction * v * s
        out[0, 1] = y0
        if moving:
            out[1, 0] = direction * v
    else:
        th = (s - Tl) * v / r
        x_end = x_start + direction * leg_length
        out[0, 0] = x_end + direction * r * math.sin(th)
        out[0, 1] = y0 + side * r * (1.0 - math.cos(th))
        out[1, 0] = direction * v * math.cos(th)
        out[1, 1] = side * v * math.sin(th)
        out[2, 0] = -direction * v * v / r * math.sin(th)
        out[2, 1] = side * v * v / r * math.cos(th)
    for k in range(d):
        out[0, k] = q[o + k] + out[0, k]


@kernel
def _waypoints(t, q, o, d, npts, out):  # pragma: no cover - compiled
    """:class:`Waypoints` at ``t``; parameters ``q[o:]``: points (npts d), durations
    (npts - 1), starts (npts)."""
    pd = o + npts * d
    ps = pd + npts - 1
    if t <= q[ps]:
        for k in range(d):
            out[0, k] = q[o + k]
            out[1, k] = 0.0
            out[2, k] = 0.0
        return
    if t >= q[ps + npts - 1]:
        for k in range(d):
            out[0, k] = q[o + (npts - 1) * d + k]
            out[1, k] = 0.0
            out[2, k] = 0.0
        return
    i = 0
    while i + 1 < npts and q[ps + i + 1] <= t:  # searchsorted(starts, t, "right") - 1
        i += 1
    T = q[pd + i]
    s, ds, dds = smoothstep5_k((t - q[ps + i]) / T)
    dv = ds / T
    da = dds / (T * T)
    for k in range(d):
        p0 = q[o + i * d + k]
        dk = q[o + (i + 1) * d + k] - p0
        out[0, k] = p0 + s * dk
        out[1, k] = dv * dk
        out[2, k] = da * dk


@kernel
def eval_nodes(t, nodes, q, d, ext, out):  # pragma: no cover - compiled
    """Every node of a program at ``t``: ``out[i] = (p, v, a)`` of node ``i``, (3, d) each.

    ``nodes`` is (N, 4): code, parameter offset, child a, child b (children precede their
    parent); ``q`` the float parameters; ``ext`` (E, 3, d) the triples of ``EXTERNAL`` nodes
    (child a is their row).
    """
    for i in range(nodes.shape[0]):
        code = nodes[i, 0]
        o = nodes[i, 1]
        r = out[i]
        if code == HOLD:
            for k in range(d):
                r[0, k] = q[o + k]
                r[1, k] = 0.0
                r[2, k] = 0.0
        elif code == LINE:
            dt = t - q[o + 2 * d]
            for k in range(d):
                r[0, k] = q[o + k] + q[o + d + k] * dt
                r[1, k] = q[o + d + k]
                r[2, k] = 0.0
        elif code == SINUSOID:
            w = q[o + 3 * d]
            arg = w * t + q[o + 3 * d + 1]
            s = math.sin(arg)
            c = math.cos(arg)
            wc = w * c
            ws = -w * w * s
            for k in range(d):
                amp = q[o + 2 * d + k]
                r[0, k] = q[o + k] + q[o + d + k] * t + amp * s
                r[1, k] = q[o + d + k] + amp * wc
                r[2, k] = amp * ws
        elif code == CIRCLE:
            R = q[o + d]
            w = q[o + d + 1]
            arg = w * t + q[o + d + 2]
            s = math.sin(arg)
            c = math.cos(arg)
            for k in range(d):
                r[0, k] = q[o + k]
                r[1, k] = 0.0
                r[2, k] = 0.0
            r[0, 0] += R * c
            r[0, 1] += R * s
            r[1, 0] = -R * w * s
            r[1, 1] = R * w * c
            r[2, 0] = -R * w * w * c
            r[2, 1] = -R * w * w * s
        elif code == WAYPOINTS:
            _waypoints(t, q, o, d, nodes[i, 2], r)
        elif code == LAWNMOWER:
            _lawnmower(t, q, o, d, r)
        elif code == OFFSET:
            base = out[nodes[i, 2]]
            for k in range(d):
                r[0, k] = base[0, k] + q[o + k]
                r[1, k] = base[1, k]
                r[2, k] = base[2, k]
        elif code == BLEND:
            old = out[nodes[i, 2]]
            new = out[nodes[i, 3]]
            ts = q[o]
            T = q[o + 1]
            if T <= 0.0 or t >= ts + T:
                r[:, :] = new
            elif t <= ts:
                r[:, :] = old
            else:
                s, ds, dds = smoothstep5_k((t - ts) / T)
                ds /= T
                dds /= T * T
                for k in range(d):
                    dq = new[0, k] - old[0, k]
                    dv = new[1, k] - old[1, k]
                    r[0, k] = old[0, k] + s * dq
                    r[1, k] = old[1, k] + s * dv + ds * dq
                    r[2, k] = old[2, k] + s * (new[2, k] - old[2, k]) + 2.0 * ds * dv + dds * dq
        else:  # EXTERNAL
            r[:, :] = ext[nodes[i, 2]]


# ------------------------------------------------------------------ encoding (Python)
class Program:
    """The flat form of a list of trajectories (one per vehicle), see the module docstring.

    ``nodes`` (N, 4) int64, ``params`` float64, ``roots`` (n,) int64 (the node of each
    vehicle), ``external`` the trajectories evaluated in Python (their ``ext`` row order).
    """

    def __init__(self, trajectories, dim: int) -> None:
        self.dim = dim
        self._rows: list[list[int]] = []
        self._par: list[float] = []
        self._seen: dict[int, int] = {}
        self.external: list[Trajectory] = []
        self.roots = np.array([self._node(tr) for tr in trajectories], dtype=np.int64)
        self.nodes = np.array(self._rows, dtype=np.int64).reshape(-1, NODE_INTS)
        self.params = np.array(self._par, dtype=float)
        del self._rows, self._par, self._seen

    def _vec(self, x) -> None:
        a = np.asarray(x, dtype=float).ravel()
        if a.size != self.dim:
            raise ValueError(f"trajectory vector of size {a.size} in a {self.dim}-D team")
        self._par.extend(float(v) for v in a)

    def _node(self, tr: Trajectory) -> int:
        got = self._seen.get(id(tr))
        if got is not None:
            return got
        a = b = 0
        code = EXTERNAL
        if type(tr) is Offset:
            a = self._node(tr.base)
        elif type(tr) is Blend:
            a, b = self._node(tr.old), self._node(tr.new)
        o = len(self._par)
        t = type(tr)
        if t is Hold:
            code = HOLD
            self._vec(tr.point)
        elif t is Line:
            code = LINE
            self._vec(tr.origin)
            self._vec(tr.velocity)
            self._par.append(float(tr.t0))
        elif t is Sinusoid:
            code = SINUSOID
            self._vec(tr.origin)
            self._vec(tr.velocity)
            self._vec(tr.amplitude)
            self._par += [float(tr._w), float(tr.phase)]
        elif t is Circle:
            code = CIRCLE
            self._vec(tr.center)
            self._par += [float(tr.radius), float(tr._w), float(tr.phase)]
        elif t is Waypoints:
            code = WAYPOINTS
            a = int(tr._pts.shape[0])
            for p in tr._pts:
                self._vec(p)
            self._par += [float(x) for x in tr._dur] + [float(x) for x in tr._starts]
        elif t is LawnMower:
            code = LAWNMOWER
            self._vec(tr.origin)
            self._par += [
                float(tr.leg_length),
                float(tr.lane_spacing),
                float(tr.speed),
                float(tr.legs),
                float(tr.side),
                float(tr.t0),
                float(tr._r),
                float(tr._Tleg),
                float(tr._Tturn),
                float(tr._end()),
            ]
        elif t is Offset:
            code = OFFSET
            self._vec(tr.offset)
        elif t is Blend:
            code = BLEND
            self._par += [float(tr.t_start), float(tr.duration)]
        else:
            a = len(self.external)
            self.external.append(tr)
        self._rows.append([code, o, a, b])
        idx = len(self._rows) - 1
        self._seen[id(tr)] = idx
        return idx

    def fill_external(self, t: float, ext: np.ndarray) -> None:
        """``ext[j] = external[j](t)`` (the Python-evaluated nodes), ``ext`` (E, 3, d)."""
        for j, tr in enumerate(self.external):
            ext[j, 0], ext[j, 1], ext[j, 2] = tr(t)


def encode(trajectories, dim: int) -> Program:
    """The :class:`Program` of ``trajectories`` (one per vehicle) in a ``dim``-D team."""
    return Program(trajectories, dim)


def evaluate(program: Program, t: float) -> np.ndarray:
    """``(3, n, d)``: desired position, velocity and acceleration of every vehicle at ``t``
    (compiled nodes; the ``EXTERNAL`` ones in Python)."""
    d = program.dim
    N = program.nodes.shape[0]
    ext = np.zeros((max(len(program.external), 1), 3, d))
    program.fill_external(t, ext)
    out = np.empty((max(N, 1), 3, d))
    eval_nodes(float(t), program.nodes, program.params, d, ext, out)
    return np.ascontiguousarray(out[program.roots].transpose(1, 0, 2))


__all__ = [
    "BLEND",
    "CIRCLE",
    "EXTERNAL",
    "HOLD",
    "LAWNMOWER",
    "LINE",
    "OFFSET",
    "Program",
    "SINUSOID",
    "WAYPOINTS",
    "encode",
    "eval_nodes",
    "evaluate",
    "log_ramp_k",
    "smoothstep5_k",
]
