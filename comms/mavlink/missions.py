"""The MAVLink mission microservice: upload, download, clear, set current; `.plan` files.

:class:`MissionProtocol` is the vehicle side of the mission protocol as PX4 runs it, with no
socket: :meth:`MissionProtocol.handle` takes one MISSION_* message and returns the replies
(``(message, address)`` pairs); :meth:`MissionProtocol.tick` re-requests a missing item after
``retry`` seconds and gives the transfer up (MISSION_ACK ``OPERATION_CANCELLED``) after
``retries`` tries.  Upload: MISSION_COUNT -> MISSION_REQUEST_INT for each item ->
MISSION_ITEM_INT (MISSION_ITEM accepted too) -> MISSION_ACK.  Refusals, as PX4 gives them:
``NO_SPACE`` (more than :data:`MAX_ITEMS`), ``UNSUPPORTED`` (a command the vehicle cannot fly,
or fence / rally plans), ``UNSUPPORTED_FRAME``, ``INVALID_PARAMn`` (a non-finite or
out-of-range value), ``INVALID_SEQUENCE`` (an item ahead of the one requested: the request is
repeated), ``DENIED`` (another client's transfer is running).  A duplicate of an item already
received is ignored and the expected one requested again.  An upload replaces the mission only
once complete and valid.

:func:`load_plan` reads a QGroundControl ``.plan`` (JSON) or a ``QGC WPL 110`` waypoint file
into the same :class:`MissionItem` list an upload produces.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from refswarm.comms.mavlink.protocol import mavlink

M = mavlink
MAX_ITEMS = 500

NAV_COMMANDS = frozenset({M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
                          M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_LOITER_TIME,
                          M.MAV_CMD_NAV_LOITER_UNLIM})  # fmt: skip
DO_COMMANDS = frozenset({M.MAV_CMD_DO_CHANGE_SPEED})
SUPPORTED = NAV_COMMANDS | DO_COMMANDS
POSITION_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT,
                             M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                             M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})  # fmt: skip
RELATIVE_FRAMES = frozenset({M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})


@dataclass(frozen=True)
class MissionItem:
    """One mission item as MISSION_ITEM_INT carries it (``x``, ``y``: 1e-7 degrees)."""

    command: int
    frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = math.nan
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1

    @property
    def lat(self) -> float:
        return self.x * 1e-7

    @property
    def lon(self) -> float:
        return self.y * 1e-7

    def has_position(self) -> bool:
        return self.frame in POSITION_FRAMES and not (self.x == 0 and self.y == 0)

    def altitude_amsl(self, home_alt: float) -> float:
        return self.z + (home_alt if self.frame in RELATIVE_FRAMES else 0.0)


def validate(item: MissionItem) -> int:
    """``MAV_MISSION_ACCEPTED`` or the MAV_MISSION_RESULT refusing ``item``."""
    if item.command not in SUPPORTED:
        return M.MAV_MISSION_UNSUPPORTED
    if item.command in NAV_COMMANDS and item.command != M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        if item.frame not in POSITION_FRAMES:
            return M.MAV_MISSION_UNSUPPORTED_FRAME
        if not -90e7 <= item.x <= 90e7:
            return M.MAV_MISSION_INVALID_PARAM5_X
        if not -180e7 <= item.y <= 180e7:
            return M.MAV_MISSION_INVALID_PARAM6_Y
        if not math.isfinite(item.z) or abs(item.z) > 10_000.0:
            return M.MAV_MISSION_INVALID_PARAM7
    p1, p2 = item.param1, item.param2
    if item.command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME):
        if not (math.isfinite(p1) and 0.0 <= p1 <= 3600.0):
            return M.MAV_MISSION_INVALID_PARAM1  # hold / loiter time [s]
    if item.command == M.MAV_CMD_NAV_WAYPOINT and not (math.isfinite(p2) and p2 >= 0.0):
        return M.MAV_MISSION_INVALID_PARAM2  # acceptance radius [m]
    if item.command == M.MAV_CMD_DO_CHANGE_SPEED and not (math.isfinite(p2) and p2 <= 20.0):
        return M.MAV_MISSION_INVALID_PARAM2  # speed [m/s] (-1: no change, -2: default)
    return M.MAV_MISSION_ACCEPTED


def item_from_message(msg) -> MissionItem:
    """A MissionItem from MISSION_ITEM_INT, or MISSION_ITEM (degrees as floats)."""
    if msg.get_type() == "MISSION_ITEM_INT":
        x, y = int(msg.x), int(msg.y)
    else:
        ok = math.isfinite(msg.x) and math.isfinite(msg.y)
        x, y = (int(round(msg.x * 1e7)), int(round(msg.y * 1e7))) if ok else (2**31, 2**31)
        frame = int(msg.frame)
        if frame == M.MAV_FRAME_GLOBAL_INT:
            frame = M.MAV_FRAME_GLOBAL
        return MissionItem(int(msg.command), frame, float(msg.param1), float(msg.param2),
                           float(msg.param3), float(msg.param4), x, y, float(msg.z),
                           int(msg.autocontinue))  # fmt: skip
    return MissionItem(int(msg.command), int(msg.frame), float(msg.param1), float(msg.param2),
                       float(msg.param3), float(msg.param4), x, y, float(msg.z),
                       int(msg.autocontinue))  # fmt: skip


class MissionProtocol:
    """Mission transfers of one vehicle (module docstring).  ``items`` is the mission;
    ``changed`` is set when a new mission (or none) was stored, for the executor to pick up."""

    def __init__(self, mav, system_id: int, component_id: int = 1, retry: float = 0.5,
                 retries: int = 5) -> None:  # fmt: skip
        self.mav = mav
        self.sid = int(system_id)
        self.cid = int(component_id)
        self.retry = retry
        self.retries = retries
        self.items: list[MissionItem] = []
        self.changed = False
        self.current = 0
        self.refused = 0  # uploads refused or abandoned
        self._up: dict | None = None  # the upload under way

    # ------------------------------------------------------------------ helpers
    def _ack(self, msg, result: int, mission_type: int = 0):
        return self.mav.mission_ack_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), result, mission_type
        )

    def _request(self, up: dict):
        enc = self.mav.mission_request_int_encode if up["int"] else self.mav.mission_request_encode
        return enc(up["sys"], up["comp"], up["seq"], 0)

    def item_message(self, seq: int, target: tuple[int, int], as_int: bool = True):
        it = self.items[seq]
        cur = int(seq == self.current)
        if as_int:
            return self.mav.mission_item_int_encode(
                *target, seq, it.frame, it.command, cur, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, 0,
            )  # fmt: skip
        frame = M.MAV_FRAME_GLOBAL if it.frame == M.MAV_FRAME_GLOBAL_INT else it.frame
        if frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
            frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT
        return self.mav.mission_item_encode(
            *target, seq, frame, it.command, cur, it.autocontinue,
            it.param1, it.param2, it.param3, it.param4, it.lat, it.lon, it.z, 0,
        )  # fmt: skip

    def store(self, items: list[MissionItem]) -> None:
        """Replace the mission (a complete, validated upload or a loaded plan)."""
        self.items = list(items)
        self.current = 0
        self.changed = True

    # ------------------------------------------------------------------ protocol
    def handle(self, msg, addr, now: float) -> list[tuple[object, object]]:
        """Replies to one MISSION_* message (``(message, address)`` pairs)."""
        if msg.target_system != self.sid or msg.target_component not in (0, self.cid):
            return []
        kind = msg.get_type()
        mtype = int(getattr(msg, "mission_type", 0))
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "MISSION_COUNT":
            if mtype != M.MAV_MISSION_TYPE_MISSION:
                return [(self._ack(msg, M.MAV_MISSION_UNSUPPORTED, mtype), addr)]
            up = self._up
            if up is not None and (up["addr"], up["sys"]) != (addr, src[0]):
                return [(self._ack(msg, M.MAV_MISSION_DENIED), addr)]
            count = int(msg.count)
            if count > MAX_ITEMS:
                self.refused += 1
                return [(self._ack(msg, M.MAV_MISSION_NO_SPACE), addr)]
            if count == 0:
                self._up = None
                self.store([])
                return [(self._ack(msg, M.MAV_MISSION_ACCEPTED), addr)]
            self._up = {"addr": addr, "sys": src[0], "comp": src[1], "count": count, "seq": 0,
                        "items": [], "int": True, "sent": now, "tries": 1}  # fmt: skip
            return [(self._request(self._up), addr)]
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            up = self._up
            if up is None or (up["addr"], up["sys"]) != (addr, src[0]):
                return []  # no upload from this client: PX4 ignores stray items
            seq = int(msg.seq)
            if seq < up["seq"]:
                up["sent"], up["tries"] = now, up["tries"] + 1
                return [(self._request(up), addr)]  # a duplicate: ask again for the next one
            if seq > up["seq"]:
                return [(self._ack(msg, M.MAV_MISSION_INVALID_SEQUENCE), addr),
                        (self._request(up), addr)]  # fmt: skip
            up["int"] = kind == "MISSION_ITEM_INT"
            item = item_from_message(msg)
            result = validate(item)
            if result != M.MAV_MISSION_ACCEPTED:
                self._up = None
                self.refused += 1
                return [(self._ack(msg, result), addr)]
            up["items"].append(item)
            up["seq"] += 1
            if up["seq"] == up["count"]:
                self._up = None
                self.store(up["items"])
                return [(self._ack(msg, M.MAV_MISSION_ACCEPTED), addr)]
            up["sent"], up["tries"] = now, 1
            return [(self._request(up), addr)]
        if kind == "MISSION_REQUEST_LIST":
            n = len(self.items) if mtype == M.MAV_MISSION_TYPE_MISSION else 0
            return [(self.mav.mission_count_encode(*src, n, mtype), addr)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)
            if mtype != M.MAV_MISSION_TYPE_MISSION or not 0 <= seq < len(self.items):
                return [(self._ack(msg, M.MAV_MISSION_INVALID_SEQUENCE, mtype), addr)]
            return [(self.item_message(seq, src, kind == "MISSION_REQUEST_INT"), addr)]
        if kind == "MISSION_CLEAR_ALL":
            if mtype not in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_ALL):
                return [(self._ack(msg, M.MAV_MISSION_UNSUPPORTED, mtype), addr)]
            self.store([])
            return [(self._ack(msg, M.MAV_MISSION_ACCEPTED, mtype), addr)]
        if kind == "MISSION_SET_CURRENT":
            if not self.set_current(int(msg.seq)):
                return [(self._ack(msg, M.MAV_MISSION_INVALID_SEQUENCE), addr)]
            return []  # the executor announces MISSION_CURRENT
        if kind == "MISSION_ACK":
            return []  # the end of a download
        return []

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        self.current = seq
        self.changed = True
        return True

    def tick(self, now: float) -> list[tuple[object, object]]:
        """Re-request a missing item, or give the upload up."""
        up = self._up
        if up is None or now - up["sent"] < self.retry:
            return []
        if up["tries"] >= self.retries:
            self._up = None
            self.refused += 1
            ack = self.mav.mission_ack_encode(
                up["sys"], up["comp"], M.MAV_MISSION_OPERATION_CANCELLED, 0
            )
            return [(ack, up["addr"])]
        up["sent"], up["tries"] = now, up["tries"] + 1
        return [(self._request(up), up["addr"])]


# --------------------------------------------------------------------------- plan files
class PlanFileError(ValueError):
    """A plan file that cannot be flown: the message names file, line (or item) and field."""


def _plan_item(path: Path, where: str, d: dict) -> MissionItem:
    try:
        cmd = int(d["command"])
        frame = int(d.get("frame", M.MAV_FRAME_GLOBAL_RELATIVE_ALT))
        params = list(d["params"])
    except (KeyError, TypeError, ValueError) as exc:
        raise PlanFileError(f"{path}: {where}: field {exc}: missing or not a number") from None
    if len(params) != 7:
        raise PlanFileError(f"{path}: {where}: field params: expected 7 values")
    vals = [math.nan if p is None else p for p in params]
    try:
        vals = [float(v) for v in vals]
    except (TypeError, ValueError):
        raise PlanFileError(f"{path}: {where}: field params: not numbers") from None
    lat, lon = vals[4], vals[5]
    x = int(round(lat * 1e7)) if math.isfinite(lat) else 0
    y = int(round(lon * 1e7)) if math.isfinite(lon) else 0
    if frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT:
        frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    elif frame == M.MAV_FRAME_GLOBAL:
        frame = M.MAV_FRAME_GLOBAL_INT
    item = MissionItem(cmd, frame, *vals[:4], x, y, vals[6], int(bool(d.get("autoContinue", 1))))
    result = validate(item)
    if result != M.MAV_MISSION_ACCEPTED:
        name = M.enums["MAV_MISSION_RESULT"][result].name
        raise PlanFileError(f"{path}: {where}: command {cmd}: {name}")
    return item


def load_plan(path: str | Path) -> tuple[list[MissionItem], tuple[float, float, float] | None]:
    """Items of a QGroundControl ``.plan`` (JSON) or ``QGC WPL 110`` file, and the plan's
    home (``plannedHomePosition`` / item 0 of a WPL file) if it has one.

    A ``.plan``'s ``SimpleItem`` entries are read (complex survey items are refused, naming
    them); every item is validated as an upload would be.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanFileError(f"{path}: cannot read: {exc}") from None
    if text.startswith("QGC WPL"):
        return _load_wpl(path, text)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanFileError(f"{path}:{exc.lineno}: not JSON: {exc.msg}") from None
    mission = doc.get("mission") if isinstance(doc, dict) else None
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise PlanFileError(f"{path}: field mission.items: missing (not a QGC .plan)")
    items = []
    for k, d in enumerate(mission["items"]):
        where = f"mission.items[{k}]"
        if not isinstance(d, dict) or d.get("type") != "SimpleItem":
            kind = d.get("complexItemType", d.get("type")) if isinstance(d, dict) else d
            raise PlanFileError(f"{path}: {where}: field type: {kind!r} unsupported")
        items.append(_plan_item(path, where, d))
    home = None
    hp = mission.get("plannedHomePosition")
    if isinstance(hp, list) and len(hp) == 3 and all(isinstance(v, (int, float)) for v in hp):
        home = (float(hp[0]), float(hp[1]), float(hp[2]))
    return items, home


def _load_wpl(path: Path, text: str):
    items = []
    home = None
    for no, line in enumerate(text.splitlines()[1:], start=2):
        if not line.strip():
            continue
        cols = line.split("\t") if "\t" in line else line.split()
        if len(cols) != 12:
            raise PlanFileError(f"{path}:{no}: expected 12 tab-separated fields")
        try:
            seq, _cur, frame, cmd = (int(c) for c in cols[:4])
            p = [float(c) for c in cols[4:11]]
            auto = int(cols[11])
        except ValueError:
            raise PlanFileError(f"{path}:{no}: a field is not a number") from None
        if seq == 0 and frame == M.MAV_FRAME_GLOBAL and cmd == M.MAV_CMD_NAV_WAYPOINT:
            home = (p[4], p[5], p[6])  # item 0 of a WPL file is the home position
            continue
        d = {"command": cmd, "frame": frame, "params": p, "autoContinue": auto}
        items.append(_plan_item(path, f"line {no}", d))
    return items, home
