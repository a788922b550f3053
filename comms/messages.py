"""Team messages: global decisions, local reports, acknowledgements, checksums (plain data).

The global decision of §10.2.1 carries a task number and a time stamp; the spec (§1.4, §4.3)
adds issuer, per-issuer sequence number, an integer effective tick and an optional payload.
DESIGN.md adds the run id and an authentication tag.  Encoding is compact little-endian
binary (``struct``); the tag is HMAC-SHA256 over the whole message, truncated to
:data:`TAG_BYTES` = 8 bytes (64 bits; MAVLink 2 signing uses 48).

Layouts (bytes):

* Decision ``D``: kind 1 | issuer 1 | seq 2 | task 1 | tick 4 | ref 1 | payload | tag 8
* Report ``R``:   kind 1 | issuer 1 | seq 2 | event 1 | tick 4 | ref 1 | payload | tag 8
  (the run id is not sent but authenticated, as in ack sets: 4 bytes less on every decision,
  report and repair copy, docs/reliable-delivery.md)
* Ack ``A``:      kind 1 | run 4 | sender 1 | issuer 1 | msg kind 1 | seq 2 | tag 8
* Checksum ``C``: kind 1 | run 4 | issuer 1 | tick 4 | digest 8 | tag 8
* Ack set ``K`` (aggregated acknowledgement, docs/reliable-delivery.md): kind 1 | sender 1 |
  sender's tick mod 2^16 2 | count 1 | count x (issuer 1 | msg kind 1 | seq 2) | tag 8; the
  run id is not sent but authenticated (the tag covers run 4 + the message)
* Repair ``P`` (a copy addressed to the vehicles that have not acknowledged): kind 1 |
  copy's send tick mod 2^16 2 | count 1 | addressee ids (1 each) | the original message
  without its tag | tag 8 (over run 4 + the whole repair)
* State ``S`` (the 10 Hz position broadcast of the bandwidth baseline, never sent):
  kind 1 | run 4 | issuer 1 | tick 4 | position, velocity (dim float32 each) | tag 8

Payload: ``flags 1`` (bit 0-1: point dimension 0/2/3; bit 6: a velocity follows the point, a
*state* ``position, velocity``; bit 7: a route follows) ``| point (dim float32, 2 dim with bit 6)
| count 1 | vehicle ids (1 each)`` and, with bit 7, a waypoint :class:`Route`:
``count 1 | dim 1 | count x (waypoint dim float32 | hold 2 (0.1 s) | speed 2 (cm/s))``, 16 bytes
a waypoint in 3-D (12 in 2-D), at most :data:`MAX_ROUTE` waypoints (a 10-waypoint route is a
182-byte decision, as much as 4.3 of the baseline's 42-byte 3-D position broadcasts).

The tick is a uint32 (at 100 Hz that is 497 days; the spec's int64 is not needed).  Points are rounded to float32 *when the message is built*, so the issuer applies
exactly the bits every receiver decodes.

Anything malformed raises :class:`MessageError`; a bad tag raises :class:`AuthenticationError`.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
from dataclasses import dataclass, field

import numpy as np

TAG_BYTES = 8
KIND_DECISION = ord("D")
KIND_REPORT = ord("R")
KIND_ACK = ord("A")
KIND_CHECKSUM = ord("C")
KIND_STATE = ord("S")
KIND_ACKSET = ord("K")
KIND_REPAIR = ord("P")

EVENT_TARGET_DETECTED = 1
EVENT_TARGET_REACHED = 2
EVENT_VEHICLE_LOST = 3
EVENT_LOG_REQUEST = 4  # "send me your decision log" (catch-up after a long outage)
EVENT_VEHICLE_BACK = 5  # "I was cut off and hear the team again" (payload: my state)
EVENT_NAMES = {
    EVENT_LOG_REQUEST: "log_request",
    EVENT_TARGET_DETECTED: "target_detected",
    EVENT_TARGET_REACHED: "target_reached",
    EVENT_VEHICLE_LOST: "vehicle_lost",
    EVENT_VEHICLE_BACK: "vehicle_back",
}

_HEAD = struct.Struct("<BBHBIB")  # kind, issuer, seq, task/event, tick, ref (run: in the tag)
#: kinds whose run id is authenticated (in the tag) but not sent
_RUN_IN_TAG = frozenset((ord("K"), ord("D"), ord("R"), ord("P")))
_ACK = struct.Struct("<BIBBBH")
_CHECK = struct.Struct("<BIBI8s")
_STATE_HEAD = struct.Struct("<BIBI")
_ACKSET_HEAD = struct.Struct("<BBHB")  # kind, sender, tick16, count
_ACK_ENTRY = struct.Struct("<BBH")  # issuer, message kind, seq
_REPAIR_HEAD = struct.Struct("<BHB")  # kind, tick16, count
_ROUTE_HEAD = struct.Struct("<BB")  # waypoint count, dimension
_ROUTE_EXTRA = struct.Struct("<HH")  # hold [0.1 s], speed [cm/s]
FLAG_ROUTE = 0x80
FLAG_STATE = 0x40  # the point is a state: position then velocity (2 x dim numbers)

#: Most waypoints in one route decision (a ground station's mission for the team).
MAX_ROUTE = 100


class MessageError(ValueError):
    """A message that cannot be decoded (truncated, unknown kind, bad lengths)."""


class AuthenticationError(MessageError):
    """A message whose tag does not match (forged, corrupted or from another run)."""


def run_key(run_id: str, seed: int) -> bytes:
    """Per-run HMAC key.  In a deployment it is distributed out of band with the mission."""
    return hashlib.sha256(f"refswarm|{run_id}|{seed}".encode()).digest()


def run_tag(run_id: str) -> int:
    """32-bit run identifier carried by every message."""
    return int.from_bytes(hashlib.sha256(run_id.encode()).digest()[:4], "little")


def _f32(point) -> tuple[float, ...] | None:
    if point is None:
        return None
    return tuple(float(v) for v in np.asarray(point, dtype=np.float32).ravel())


@dataclass(frozen=True)
class Route:
    """A waypoint route carried by a decision (the team frame of the mission, m).

    ``points[j]`` is waypoint ``j``, ``holds[j]`` the time held there [s], ``speeds[j]`` the
    speed of the leg that ends there [m/s].  Values are quantised to what the wire carries
    (float32 points, 0.1 s, 1 cm/s) when the route is built, so the issuer applies exactly the
    bits every receiver decodes.  Raises :class:`MessageError` for a route that cannot be sent.
    """

    points: tuple[tuple[float, ...], ...]
    holds: tuple[float, ...]
    speeds: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.points)
        if not 1 <= n <= MAX_ROUTE:
            raise MessageError(f"a route holds 1 to {MAX_ROUTE} waypoints, got {n}")
        if len(self.holds) != n or len(self.speeds) != n:
            raise MessageError("a route needs one hold and one speed per waypoint")
        pts = np.asarray(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or not np.all(np.isfinite(pts)):
            raise MessageError("route waypoints must be finite, 2 or 3 coordinates each")
        if np.any(np.abs(pts) > 3.0e38):
            raise MessageError("route waypoint out of float32 range")
        holds = [round(float(h) * 10.0) for h in self.holds]
        speeds = [round(float(v) * 100.0) for v in self.speeds]
        if not all(0 <= h <= 65535 for h in holds):
            raise MessageError("route hold times must be in [0, 6553.5] s")
        if not all(1 <= v <= 65535 for v in speeds):
            raise MessageError("route speeds must be in [0.01, 655.35] m/s")
        object.__setattr__(self, "points", tuple(_f32(p) for p in pts))
        object.__setattr__(self, "holds", tuple(h / 10.0 for h in holds))
        object.__setattr__(self, "speeds", tuple(v / 100.0 for v in speeds))

    @property
    def dim(self) -> int:
        return len(self.points[0])


@dataclass(frozen=True)
class Decision:
    """A global decision (§10.2.1): issuer, sequence, task number, effective tick, payload."""

    issuer: int
    seq: int
    task: int
    tick: int
    ref: int = 0
    point: tuple[float, ...] | None = None
    vehicles: tuple[int, ...] = ()
    route: Route | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", _f32(self.point))
        object.__setattr__(self, "vehicles", tuple(int(v) for v in self.vehicles))

    @property
    def key(self) -> tuple[int, int]:
        """Deduplication key (issuer, sequence)."""
        return (self.issuer, self.seq)

    @property
    def order(self) -> tuple[int, int, int]:
        """Total order of the log (docs/ch10-cooperative.md §4.3): (stamp, issuer, sequence)."""
        return (self.tick, self.issuer, self.seq)


@dataclass(frozen=True)
class Report:
    """A local event reported to the decision maker (for example a target detection)."""

    issuer: int
    seq: int
    event: int
    tick: int
    ref: int = 0
    point: tuple[float, ...] | None = None
    vehicles: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", _f32(self.point))
        object.__setattr__(self, "vehicles", tuple(int(v) for v in self.vehicles))

    @property
    def key(self) -> tuple[int, int]:
        return (self.issuer, self.seq)


@dataclass(frozen=True)
class Ack:
    """Acknowledgement of message (issuer, seq) of the given kind by ``sender``."""

    sender: int
    issuer: int
    kind: int
    seq: int


@dataclass(frozen=True)
class AckSet:
    """One acknowledgement of several messages ``(issuer, kind, seq)`` by ``sender``, sent at
    the sender's tick ``tick`` (carried mod 2^16; :func:`unwrap16` recovers it)."""

    sender: int
    tick: int
    entries: tuple[tuple[int, int, int], ...]


@dataclass(frozen=True)
class Repair:
    """A repair copy of ``inner`` sent at ``tick`` (mod 2^16) for the vehicles ``to`` only."""

    to: tuple[int, ...]
    tick: int
    inner: Decision | Report


def unwrap16(value: int, near: int) -> int:
    """The tick congruent to ``value`` mod 2^16 closest to ``near`` (a tick within 327 s)."""
    base = near - ((near - value) % 65536)
    return base + 65536 if near - base > 32768 else base


@dataclass(frozen=True)
class Checksum:
    """A quantised digest of the sender's replica state at ``tick`` (a cheap consistency check)."""

    issuer: int
    tick: int
    digest: bytes = field(default=b"\0" * 8)


def _payload(point, vehicles, route: Route | None = None) -> bytes:
    size = 0 if point is None else len(point)
    state = size in (4, 6)
    dim = size // 2 if state else size
    if dim not in (0, 2, 3):
        raise MessageError(
            f"payload point must have 2 or 3 coordinates (or 4 or 6: a state), got {size}"
        )
    if len(vehicles) > 255:
        raise MessageError("too many vehicle ids in payload")
    out = bytes([dim | (FLAG_ROUTE if route is not None else 0) | (FLAG_STATE if state else 0)])
    if size:
        out += struct.pack(f"<{size}f", *point)
    out += bytes([len(vehicles)]) + bytes(vehicles)
    if route is None:
        return out
    parts = [_ROUTE_HEAD.pack(len(route.points), route.dim)]
    for p, h, v in zip(route.points, route.holds, route.speeds, strict=True):
        parts.append(struct.pack(f"<{route.dim}f", *p))
        parts.append(_ROUTE_EXTRA.pack(round(h * 10.0), round(v * 100.0)))
    return out + b"".join(parts)


def _parse_route(buf: bytes) -> Route:
    if len(buf) < _ROUTE_HEAD.size:
        raise MessageError("route truncated")
    count, dim = _ROUTE_HEAD.unpack_from(buf)
    if dim not in (2, 3) or not 1 <= count <= MAX_ROUTE:
        raise MessageError(f"bad route header ({count} waypoints, dim {dim})")
    size = 4 * dim + _ROUTE_EXTRA.size
    if len(buf) != _ROUTE_HEAD.size + count * size:
        raise MessageError("route length mismatch")
    points, holds, speeds = [], [], []
    for j in range(count):
        at = _ROUTE_HEAD.size + j * size
        points.append(struct.unpack_from(f"<{dim}f", buf, at))
        h, v = _ROUTE_EXTRA.unpack_from(buf, at + 4 * dim)
        holds.append(h / 10.0)
        speeds.append(v / 100.0)
    return Route(tuple(points), tuple(holds), tuple(speeds))  # validates (finite, speed > 0)


def _parse_payload(buf: bytes):
    if len(buf) < 2:
        raise MessageError("payload too short")
    dim = buf[0] & ~(FLAG_ROUTE | FLAG_STATE)
    has_route, state = bool(buf[0] & FLAG_ROUTE), bool(buf[0] & FLAG_STATE)
    if dim not in (0, 2, 3) or (state and not dim):
        raise MessageError(f"bad payload point dimension {dim}")
    size = 2 * dim if state else dim
    pos = 1 + 4 * size
    if len(buf) < pos + 1:
        raise MessageError("payload truncated")
    point = struct.unpack(f"<{size}f", buf[1:pos]) if size else None
    count = buf[pos]
    ids = buf[pos + 1 : pos + 1 + count]
    if len(ids) != count:
        raise MessageError("payload vehicle list length mismatch")
    rest = buf[pos + 1 + count :]
    if not has_route:
        if rest:
            raise MessageError("payload vehicle list length mismatch")
        return point, tuple(ids), None
    return point, tuple(ids), _parse_route(rest)


class Codec:
    """Encodes and authenticates team messages for one run (key and run id)."""

    def __init__(self, key: bytes, run: int) -> None:
        self.key = key
        self.run = run & 0xFFFFFFFF

    def _tag(self, body: bytes) -> bytes:
        return hmac.new(self.key, body, hashlib.sha256).digest()[:TAG_BYTES]

    def encode(self, msg) -> bytes:
        """Binary form of a :class:`Decision`, :class:`Report`, :class:`Ack` or :class:`Checksum`."""
        if isinstance(msg, Decision):
            body = _HEAD.pack(
                KIND_DECISION, msg.issuer, msg.seq, msg.task, msg.tick, msg.ref
            ) + _payload(msg.point, msg.vehicles, msg.route)
        elif isinstance(msg, Report):
            body = _HEAD.pack(
                KIND_REPORT, msg.issuer, msg.seq, msg.event, msg.tick, msg.ref
            ) + _payload(msg.point, msg.vehicles)
        elif isinstance(msg, Ack):
            body = _ACK.pack(KIND_ACK, self.run, msg.sender, msg.issuer, msg.kind, msg.seq)
        elif isinstance(msg, Checksum):
            body = _CHECK.pack(KIND_CHECKSUM, self.run, msg.issuer, msg.tick, msg.digest)
        elif isinstance(msg, AckSet):
            if not 0 < len(msg.entries) <= 255:
                raise MessageError("an ack set holds 1 to 255 entries")
            body = _ACKSET_HEAD.pack(
                KIND_ACKSET, msg.sender, msg.tick & 0xFFFF, len(msg.entries)
            ) + b"".join(_ACK_ENTRY.pack(*e) for e in msg.entries)
        elif isinstance(msg, Repair):
            if not 0 < len(msg.to) <= 255:
                raise MessageError("a repair names 1 to 255 addressees")
            inner = self.encode(msg.inner)[:-TAG_BYTES]
            body = (
                _REPAIR_HEAD.pack(KIND_REPAIR, msg.tick & 0xFFFF, len(msg.to))
                + bytes(msg.to)
                + inner
            )
        else:
            raise MessageError(f"cannot encode {type(msg).__name__}")
        if body[0] in _RUN_IN_TAG:
            return body + self._tag(struct.pack("<I", self.run) + body)
        return body + self._tag(body)

    def decode(self, data: bytes):
        """Inverse of :meth:`encode`; raises :class:`MessageError` / :class:`AuthenticationError`."""
        if not isinstance(data, (bytes, bytearray)) or len(data) < 1 + TAG_BYTES:
            raise MessageError("message too short")
        body, tag = bytes(data[:-TAG_BYTES]), bytes(data[-TAG_BYTES:])

        def check() -> None:
            signed = struct.pack("<I", self.run) + body if body[0] in _RUN_IN_TAG else body
            if not hmac.compare_digest(tag, self._tag(signed)):
                raise AuthenticationError("authentication tag mismatch")

        if body[0] != KIND_REPAIR:
            return self._body(body, check)
        if len(body) < _REPAIR_HEAD.size:
            raise MessageError("repair header truncated")
        _, tick16, count = _REPAIR_HEAD.unpack_from(body)
        start = _REPAIR_HEAD.size + count
        if count == 0 or len(body) <= start or body[start] not in (KIND_DECISION, KIND_REPORT):
            raise MessageError("bad repair")
        inner = self._body(body[start:], check)
        return Repair(tuple(body[_REPAIR_HEAD.size : start]), tick16, inner)

    def _body(self, body: bytes, check):
        """Parse a message body: header, then ``check()`` (the tag), run id, payload."""
        kind = body[0]
        try:
            if kind in (KIND_DECISION, KIND_REPORT):
                if len(body) < _HEAD.size:
                    raise MessageError("header truncated")
                _, issuer, seq, what, tick, ref = _HEAD.unpack_from(body)
                run = self.run  # authenticated by the tag (check)
                rest = body[_HEAD.size :]
            elif kind == KIND_ACK:
                if len(body) != _ACK.size:
                    raise MessageError("bad ack length")
                _, run, sender, issuer, mkind, seq = _ACK.unpack(body)
            elif kind == KIND_CHECKSUM:
                if len(body) != _CHECK.size:
                    raise MessageError("bad checksum length")
                _, run, issuer, tick, digest = _CHECK.unpack(body)
            elif kind == KIND_ACKSET:
                _, sender, tick, count = _ACKSET_HEAD.unpack_from(body)
                run = self.run  # authenticated by the tag (check)
                if count == 0 or len(body) != _ACKSET_HEAD.size + count * _ACK_ENTRY.size:
                    raise MessageError("bad ack set length")
                entries = tuple(
                    _ACK_ENTRY.unpack_from(body, _ACKSET_HEAD.size + j * _ACK_ENTRY.size)
                    for j in range(count)
                )
            else:
                raise MessageError(f"unknown message kind {kind}")
        except struct.error as exc:
            raise MessageError(str(exc)) from exc
        check()
        if run != self.run:
            raise AuthenticationError("message from another run")
        if kind == KIND_ACK:
            return Ack(sender, issuer, mkind, seq)
        if kind == KIND_ACKSET:
            return AckSet(sender, tick, entries)
        if kind == KIND_CHECKSUM:
            return Checksum(issuer, tick, digest)
        point, ids, route = _parse_payload(rest)
        if kind == KIND_DECISION:
            return Decision(issuer, seq, what, tick, ref, point, ids, route)
        if route is not None:
            raise MessageError("a report carries no route")
        return Report(issuer, seq, what, tick, ref, point, ids)


def state_message_size(dim: int) -> int:
    """Bytes of one baseline position/velocity broadcast with this encoding (never sent)."""
    return _STATE_HEAD.size + 2 * dim * 4 + TAG_BYTES


def quantised_digest(X: np.ndarray, quantum: float = 1e-6) -> bytes:
    """8-byte digest of a replica state quantised to ``quantum`` (m, m/s).

    Replicas that agree bit for bit give equal digests; the quantisation lets replicas built
    with different arithmetic still compare equal when they agree to ``quantum`` (except
    exactly at rounding boundaries).
    """
    q = np.round(np.asarray(X, dtype=float) / quantum).astype(np.int64)
    return hashlib.blake2b(q.tobytes(), digest_size=8).digest()


__all__ = [
    "Ack",
    "AckSet",
    "KIND_ACKSET",
    "KIND_REPAIR",
    "Repair",
    "unwrap16",
    "AuthenticationError",
    "Checksum",
    "Codec",
    "Decision",
    "EVENT_NAMES",
    "EVENT_TARGET_DETECTED",
    "EVENT_TARGET_REACHED",
    "EVENT_LOG_REQUEST",
    "EVENT_VEHICLE_BACK",
    "EVENT_VEHICLE_LOST",
    "KIND_ACK",
    "KIND_CHECKSUM",
    "KIND_DECISION",
    "KIND_REPORT",
    "MAX_ROUTE",
    "MessageError",
    "Report",
    "Route",
    "TAG_BYTES",
    "quantised_digest",
    "run_key",
    "run_tag",
    "state_message_size",
]
