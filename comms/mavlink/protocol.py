"""MAVLink 2 plumbing shared by the vehicle endpoint and the setpoint streamer.

Everything on the wire is packed and parsed by pymavlink's generated MAVLink 2 ``common``
dialect (no hand-packed bytes).  This module holds:

- the PX4 flight-mode encoding (``custom_mode = main << 16 | sub << 24``) and the ArduCopter
  mode numbers the streamer needs;
- the ``SET_POSITION_TARGET_LOCAL_NED`` type-mask bits (a set bit means "ignore");
- :class:`DatagramParser`: one UDP datagram parsed on its own (fresh parser state per
  datagram, so that a truncated datagram cannot swallow the next), signing state kept;
- :func:`signing_key` (a 64-hex-digit key or a passphrase hashed as MAVProxy does) and
  :func:`enable_signing`;
- :class:`TlogWriter`: the ``.tlog`` format (8-byte big-endian microseconds, then the raw
  packet) that pymavlink's ``mavlogdump.py`` reads;
- :func:`parse_udp_url` for ``udpin:HOST:PORT`` / ``udpout:HOST:PORT``.
"""

from __future__ import annotations

import hashlib
import os
import struct
import time
from dataclasses import dataclass
from pathlib import Path

# MAVLink 2 for any pymavlink.mavutil imported after this module (the default dialect is 1).
os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

# --------------------------------------------------------------------------- PX4 modes
PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7
PX4_AUTO_READY = 1
PX4_AUTO_TAKEOFF = 2
PX4_AUTO_LOITER = 3  # "Hold"
PX4_AUTO_MISSION = 4
PX4_AUTO_RTL = 5
PX4_AUTO_LAND = 6
PX4_POSCTL_ORBIT = 1  # sub mode of POSCTL

#: ArduCopter custom modes (the streamer's GUIDED option)
ARDUCOPTER_GUIDED = 4


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's ``custom_mode`` word: ``main << 16 | sub << 24``."""
    return (int(main) << 16) | (int(sub) << 24)


def px4_mode_parts(custom_mode: int) -> tuple[int, int]:
    """``(main, sub)`` of a PX4 ``custom_mode`` word."""
    return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF


# --------------------------------------------------------------------------- type masks
IGNORE_PX, IGNORE_PY, IGNORE_PZ = 1, 2, 4
IGNORE_VX, IGNORE_VY, IGNORE_VZ = 8, 16, 32
IGNORE_AX, IGNORE_AY, IGNORE_AZ = 64, 128, 256
FORCE_SETPOINT = 512
IGNORE_YAW = 1024
IGNORE_YAW_RATE = 2048
IGNORE_POSITION = IGNORE_PX | IGNORE_PY | IGNORE_PZ
IGNORE_VELOCITY = IGNORE_VX | IGNORE_VY | IGNORE_VZ
IGNORE_ACCELERATION = IGNORE_AX | IGNORE_AY | IGNORE_AZ

#: the common combinations of the PX4 documentation (these ignore yaw AND yaw rate)
MASK_POSITION = 3576  # 0x0DF8
MASK_VELOCITY = 3527  # 0x0DC7
MASK_ACCELERATION = 3135  # 0x0C3F
MASK_POSITION_VELOCITY = 3520  # 0x0DC0
MASK_POSITION_VELOCITY_ACCELERATION = 3072  # 0x0C00
#: the same with yaw given (yaw rate ignored): MAVSDK's set_position_ned sends 0x09F8
MASK_POSITION_YAW = 2552  # 0x09F8
MASK_POSITION_VELOCITY_ACCELERATION_YAW = 2048  # 0x0800

#: SET_ATTITUDE_TARGET type-mask bits
ATT_IGNORE_ROLL_RATE, ATT_IGNORE_PITCH_RATE, ATT_IGNORE_YAW_RATE = 1, 2, 4
ATT_IGNORE_THRUST = 64
ATT_IGNORE_ATTITUDE = 128

_EPOCH_2015 = 1420070400


def signing_timestamp(now: float | None = None) -> int:
    """MAVLink 2 signing timestamp: 10-microsecond units since 2015-01-01 UTC."""
    now = time.time() if now is None else now
    return int(max(now - _EPOCH_2015, 0.0) * 100_000)


def signing_key(text: str) -> bytes:
    """The 32-byte signing key from ``--mavlink-key``.

    64 hexadecimal digits are the key itself; anything else is a passphrase whose SHA-256 is the
    key (what MAVProxy's ``signing setup PASSPHRASE`` does, so the same words work there).
    """
    text = text.strip()
    if not text:
        raise ValueError("the MAVLink signing key is empty")
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode("utf-8")).digest()


def enable_signing(
    mav: mavlink.MAVLink, key: bytes, link_id: int = 0, accept_unsigned: tuple[int, ...] = ()
) -> None:
    """Sign everything ``mav`` sends with ``key`` and refuse unsigned incoming messages.

    ``accept_unsigned`` lists message ids still accepted unsigned (e.g. HEARTBEAT, so that a
    ground station without the key is at least seen).  Refused messages surface from the parser
    as ``BAD_DATA`` ("Invalid signature") and are counted in ``mav.signing.reject_count``.
    """
    if len(key) != 32:
        raise ValueError("a MAVLink 2 signing key has 32 bytes")
    allowed = frozenset(accept_unsigned)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = int(link_id) & 0xFF
    mav.signing.timestamp = signing_timestamp()
    mav.signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in allowed


class _Sink:
    """The ``file`` pymavlink's ``MAVLink.send`` writes to: keeps the last packed packet."""

    __slots__ = ("last",)

    def __init__(self) -> None:
        self.last = b""

    def write(self, buf: bytes) -> None:
        self.last = bytes(buf)


def new_mav(system_id: int, component_id: int) -> tuple[mavlink.MAVLink, _Sink]:
    """A pymavlink encoder/decoder whose ``send`` packs into a sink (we own the sockets)."""
    sink = _Sink()
    mav = mavlink.MAVLink(sink, srcSystem=int(system_id), srcComponent=int(component_id))
    mav.robust_parsing = True
    return mav, sink


def pack(mav: mavlink.MAVLink, sink: _Sink, msg: mavlink.MAVLink_message) -> bytes:
    """Pack ``msg`` (sequence number, signature) with pymavlink and return the bytes."""
    mav.send(msg)
    return sink.last


class DatagramParser:
    """Parse one datagram at a time with a fresh parser state (signing state is kept).

    pymavlink's parser treats its input as a byte stream: the unread tail of a truncated
    datagram would be glued to the next one and could swallow a valid packet.  Here the
    parser's buffer is emptied before every datagram, so each datagram stands alone.  Inside a
    datagram, a piece that fails (bad CRC or signature, unknown id, a length running past the
    end) is skipped by one byte and parsing resumes at the next start-of-frame byte, so a
    truncated packet followed by a valid one in the same datagram loses only itself.  At most
    ``max_bytes`` of a datagram and ``max_resyncs`` restarts are spent on it (a bound on the
    work an attacker can cause per datagram).
    """

    def __init__(self, mav: mavlink.MAVLink, max_bytes: int = 2048, max_resyncs: int = 32):
        self.mav = mav
        self.bad = 0  # BAD_DATA pieces, unknown ids and exceptions (garbage, CRC, signature)
        self.max_bytes = max_bytes
        self.max_resyncs = max_resyncs

    def _reset(self, data: bytes) -> None:
        mav = self.mav
        mav.buf = bytearray(data)
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    def parse(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """All valid messages in ``data`` (garbage counted in :attr:`bad`, never raised)."""
        data = bytes(data[: self.max_bytes])
        mav = self.mav
        out: list[mavlink.MAVLink_message] = []
        pos = 0
        resyncs = 0
        while pos < len(data):
            self._reset(data[pos:])
            failed_at = None
            while True:
                start = mav.buf_index
                try:
                    m = mav.parse_char(b"")
                except Exception:  # noqa: BLE001 - a malformed datagram must never stop us
                    m = None
                    failed_at = start
                    self.bad += 1
                    break
                if m is None:
                    if mav.buf_len() > 0 and mav.buf[mav.buf_index] in (0xFD, 0xFE):
                        failed_at = mav.buf_index  # a length running past the end
                        self.bad += 1
                    break
                kind = m.get_type()
                if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):
                    self.bad += 1
                    if kind == "BAD_DATA" and m.reason == "Bad prefix":
                        continue  # leading garbage, already skipped up to a start byte
                    failed_at = start
                    break
                out.append(m)
            if failed_at is None:
                break
            resyncs += 1
            if resyncs > self.max_resyncs:
                break
            nxt = pos + failed_at + 1
            hits = [i for i in (data.find(b"\xfd", nxt), data.find(b"\xfe", nxt)) if i >= 0]
            if not hits:
                break
            pos = min(hits)
        self._reset(b"")
        return out


class TlogWriter:
    """A ``.tlog``: each packet prefixed by its wall-clock time in microseconds (big-endian u64).

    This is the format MAVProxy writes and pymavlink's ``mavlogdump.py`` reads.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._n = 0

    def write(self, packet: bytes, now: float | None = None) -> None:
        if self._f.closed:
            return
        usec = int((time.time() if now is None else now) * 1e6)
        self._f.write(struct.pack(">Q", usec) + packet)
        self._n += 1
        if self._n % 200 == 0:
            self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


@dataclass(frozen=True)
class UdpUrl:
    """``udpin:HOST:PORT`` (listen there, answer whoever speaks) or ``udpout:HOST:PORT``."""

    mode: str
    host: str
    port: int


def parse_udp_url(url: str) -> UdpUrl:
    """Parse ``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` (``udp:`` means ``udpin:``).

    The ``://`` spelling MAVSDK uses (``udpin://0.0.0.0:14540``) is accepted too.
    """
    text = url.strip().replace("://", ":")
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in ("udp", "udpin", "udpout"):
        raise ValueError(f"expected udpin:HOST:PORT or udpout:HOST:PORT, got {url!r}")
    try:
        port = int(parts[2])
    except ValueError:
        raise ValueError(f"port of {url!r} is not an integer") from None
    mode = "udpin" if parts[0] == "udp" else parts[0]
    if not (0 if mode == "udpin" else 1) <= port < 65536:  # udpin:HOST:0 listens anywhere
        raise ValueError(f"port of {url!r} is out of range")
    return UdpUrl(mode, parts[1] or "127.0.0.1", port)


def expand_url(template: str, vehicle_id: int, base_port: int = 14540) -> str:
    """A per-vehicle URL from a template: ``{id}`` is the vehicle id, ``{port}`` is
    ``base_port + id - 1``.

    Example: ``udpin:0.0.0.0:{port}`` gives vehicle 3 ``udpin:0.0.0.0:14542``, the port a PX4
    SITL instance 3 talks to.
    """
    try:
        return template.format(id=vehicle_id, port=base_port + vehicle_id - 1)
    except (KeyError, IndexError, ValueError) as exc:
        raise ValueError(f"bad URL template {template!r}: use {{id}} and {{port}}") from exc
