"""Launcher <-> vehicle-process messages (``clock``, ``beat``, ``ack/<id>``, ``truth/<id>``): not team traffic.

Each message is ``tag 16 | header length 4 | JSON header | raw arrays``: the header names the
message ``type``, its fields and the arrays that follow (name, dtype, shape); the tag is
HMAC-SHA256 (truncated to 16 bytes) with the run's secret key, so a session outside the team
can neither advance the clock nor forge ground truth.  Arrays are raw little-endian buffers
(no pickle: nothing received is ever executed).

:class:`ControlSender` binds every message to the run (``run``: the run id) and numbers it
(``n``: 1, 2, ... per sender and channel); :class:`ControlReceiver` accepts a message only if
its tag, run and sender (the key it came on) are right and its number is strictly greater than
the last one accepted from that key, and counts every rejection per channel
(``rejected_malformed``, ``rejected_forged``, ``rejected_replayed``), so a recorded message
sent again is dropped like any other forgery (docs/control-plane.md).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import struct
import threading
from dataclasses import asdict, dataclass

import numpy as np

_TAG = 16
_LEN = struct.Struct("<I")


class WireError(ValueError):
    """A launcher/vehicle message that does not parse or authenticate."""


def wire_key(key: bytes) -> bytes:
    return hashlib.sha256(b"refswarm-wire|" + key).digest()


def pack(key: bytes, header: dict, arrays: dict[str, np.ndarray] | None = None) -> bytes:
    """Serialise ``header`` (JSON-able) and ``arrays`` and authenticate them with ``key``."""
    arrays = arrays or {}
    blobs = []
    spec = []
    for name, arr in arrays.items():
        a = np.ascontiguousarray(arr)
        if a.dtype.kind not in "fiub":
            raise WireError(f"array {name!r} has unsupported dtype {a.dtype}")
        a = a.astype(a.dtype.newbyteorder("<"), copy=False)
        spec.append([name, a.dtype.str, list(a.shape)])
        blobs.append(a.tobytes())
    head = json.dumps({**header, "arrays": spec}, separators=(",", ":")).encode()
    body = _LEN.pack(len(head)) + head + b"".join(blobs)
    return hmac.new(key, body, hashlib.sha256).digest()[:_TAG] + body


def unpack(key: bytes, data: bytes) -> tuple[dict, dict[str, np.ndarray]]:
    """Inverse of :func:`pack`; raises :class:`WireError` on a bad tag or layout."""
    if len(data) < _TAG + _LEN.size:
        raise WireError("message too short")
    tag, body = data[:_TAG], data[_TAG:]
    if not hmac.compare_digest(tag, hmac.new(key, body, hashlib.sha256).digest()[:_TAG]):
        raise WireError("authentication tag mismatch")
    (n,) = _LEN.unpack_from(body)
    try:
        header = json.loads(body[_LEN.size : _LEN.size + n])
    except ValueError as exc:
        raise WireError(f"bad header: {exc}") from None
    if not isinstance(header, dict):
        raise WireError("header is not an object")
    pos = _LEN.size + n
    arrays = {}
    try:
        for name, dtype, shape in header.pop("arrays", []):
            dt = np.dtype(dtype)
            if dt.kind not in "fiub" or not all(isinstance(x, int) and x >= 0 for x in shape):
                raise WireError(f"array {name!r} has a bad dtype or shape")
            count = int(np.prod(shape)) if shape else 1
            size = count * dt.itemsize
            if pos + size > len(body):
                raise WireError(f"array {name!r} truncated")
            arrays[str(name)] = np.frombuffer(body, dtype=dt, count=count, offset=pos).reshape(
                shape
            )
            pos += size
    except (TypeError, ValueError) as exc:  # WireError is a ValueError too
        raise WireError(f"bad array list: {exc}") from None
    return header, arrays


@dataclass
class Rejections:
    """Control messages one receiver dropped on one channel."""

    rejected_malformed: int = 0
    rejected_forged: int = 0
    rejected_replayed: int = 0

    def add(self, other: dict) -> None:
        for name in ("rejected_malformed", "rejected_forged", "rejected_replayed"):
            setattr(self, name, getattr(self, name) + int(other.get(name, 0)))

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class ControlSender:
    """Packs one channel's messages with the run id and a strictly increasing number.

    Thread-safe: number and publication happen under one lock, so the numbers reach every
    subscriber in increasing order (one Zenoh publisher delivers in order)."""

    def __init__(self, key: bytes, run_id: str, publish=None) -> None:
        self.key = key
        self.run_id = run_id
        self.n = 0
        self._publish = publish
        self._lock = threading.Lock()

    def pack(self, header: dict, arrays: dict[str, np.ndarray] | None = None) -> bytes:
        with self._lock:
            self.n += 1
            return pack(self.key, {**header, "run": self.run_id, "n": self.n}, arrays)

    def send(self, header: dict, arrays: dict[str, np.ndarray] | None = None) -> None:
        """Pack and hand to ``publish(bytes)`` as one step (numbers leave in order)."""
        with self._lock:
            self.n += 1
            data = pack(self.key, {**header, "run": self.run_id, "n": self.n}, arrays)
            self._publish(data)


class ControlReceiver:
    """Authenticates, de-duplicates and counts the control messages one process receives."""

    def __init__(self, key: bytes, run_id: str) -> None:
        self.key = key
        self.run_id = run_id
        self._last: dict[str, int] = {}
        self.channels: dict[str, Rejections] = {}

    def counters(self, channel: str) -> Rejections:
        return self.channels.setdefault(channel, Rejections())

    def reject(self, channel: str, why: str) -> None:
        """Count one rejection (``malformed``, ``forged`` or ``replayed``) on ``channel``."""
        c = self.counters(channel)
        setattr(c, f"rejected_{why}", getattr(c, f"rejected_{why}") + 1)

    def accept(
        self, channel: str, key_expr: str, data: bytes, sender: int | None = None
    ) -> tuple[dict, dict[str, np.ndarray]] | None:
        """``(header, arrays)`` of an authentic, new message from ``key_expr``, else None
        (counted).  ``sender``: the vehicle id the key names (``ack/<id>``), which the
        header's ``id`` must repeat."""
        if not isinstance(data, (bytes, bytearray)) or len(data) < _TAG + _LEN.size:
            self.reject(channel, "malformed")
            return None
        try:
            head, arrays = unpack(self.key, bytes(data))
        except WireError as exc:
            self.reject(channel, "forged" if "tag" in str(exc) else "malformed")
            return None
        n = head.get("n")
        if head.get("run") != self.run_id or (sender is not None and head.get("id") != sender):
            self.reject(channel, "forged")  # authentic but of another run or sender
            return None
        if not isinstance(n, int) or isinstance(n, bool) or not isinstance(head.get("type"), str):
            self.reject(channel, "malformed")
            return None
        if n <= self._last.get(key_expr, 0):
            self.reject(channel, "replayed")
            return None
        self._last[key_expr] = n
        return head, arrays

    def report(self) -> dict[str, dict[str, int]]:
        return {ch: c.as_dict() for ch, c in sorted(self.channels.items())}


__all__ = [
    "ControlReceiver",
    "ControlSender",
    "Rejections",
    "WireError",
    "pack",
    "unpack",
    "wire_key",
]
