"""The MAVLink parameter microservice: a PX4-named parameter set bound to the vehicle's behaviour.

:data:`PARAMETERS` lists every parameter the vehicle has, with PX4's name, unit, default and
range where PX4 has the parameter (see ``docs/mavlink.md`` for each binding and the few
deliberate differences), and refswarm's own controller gains under the ``RS_`` prefix.
:class:`ParameterTable` holds the values (range-checked; listeners are told of every change;
optionally saved to a QGroundControl ``.params`` file after every change), and
:class:`ParameterService` is the protocol state machine: PARAM_REQUEST_LIST, PARAM_REQUEST_READ,
PARAM_SET in, PARAM_VALUE (with index and count) out.  It packs with pymavlink and touches no
socket: :meth:`ParameterService.handle` returns ``(message, to_sender)`` pairs and
:meth:`ParameterService.pending` the next slice of a list being sent.

Values travel as PX4 sends them: REAL32 as the float, INT32 bit-cast into the float field
("bytewise" encoding, ``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from refswarm.comms.mavlink.protocol import mavlink

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32  # 9
INT32 = mavlink.MAV_PARAM_TYPE_INT32  # 6


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: PX4 name (at most 16 characters), default, range, type, unit, meaning."""

    name: str
    default: float
    minimum: float
    maximum: float
    kind: int = REAL32
    unit: str = ""
    doc: str = ""


#: every parameter of the vehicle (docs/mavlink.md says what each one changes)
PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("MPC_XY_VEL_MAX", 12.0, 0.0, 20.0, unit="m/s",
              doc="cap on horizontal velocity setpoints (offboard, auto modes)"),
    ParamSpec("MPC_XY_CRUISE", 5.0, 3.0, 20.0, unit="m/s",
              doc="horizontal speed of missions, goto, RTL"),
    ParamSpec("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, unit="m/s", doc="cap on climb rate"),
    ParamSpec("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, unit="m/s", doc="cap on descent rate"),
    ParamSpec("MPC_ACC_HOR", 3.0, 2.0, 15.0, unit="m/s^2",
              doc="horizontal acceleration of auto-mode trajectories"),
    ParamSpec("MPC_ACC_UP_MAX", 4.0, 2.0, 15.0, unit="m/s^2", doc="vertical acceleration up"),
    ParamSpec("MPC_ACC_DOWN_MAX", 3.0, 2.0, 15.0, unit="m/s^2", doc="vertical accel. down"),
    ParamSpec("MPC_TILTMAX_AIR", 25.0, 20.0, 70.0, unit="deg",
              doc="largest tilt the position loop commands (refswarm default 25)"),
    ParamSpec("MPC_TKO_SPEED", 1.5, 1.0, 5.0, unit="m/s", doc="takeoff climb rate"),
    ParamSpec("MPC_LAND_SPEED", 0.7, 0.6, 4.0, unit="m/s", doc="final descent rate"),
    ParamSpec("MPC_LAND_ALT1", 10.0, 0.0, 122.0, unit="m",
              doc="below this, landing slows from MPC_Z_VEL_MAX_DN"),
    ParamSpec("MPC_LAND_ALT2", 5.0, 0.0, 122.0, unit="m",
              doc="below this, landing descends at MPC_LAND_SPEED"),
    ParamSpec("MIS_TAKEOFF_ALT", 2.5, 0.0, 500.0, unit="m", doc="takeoff height above home"),
    ParamSpec("NAV_ACC_RAD", 10.0, 0.05, 200.0, unit="m",
              doc="waypoint acceptance radius (an item's own radius wins)"),
    ParamSpec("NAV_MC_ALT_RAD", 0.8, 0.05, 10.0, unit="m", doc="vertical acceptance radius"),
    ParamSpec("RTL_RETURN_ALT", 60.0, 0.0, 150.0, unit="m", doc="RTL climbs at least to this"),
    ParamSpec("COM_OF_LOSS_T", 1.0, 0.1, 60.0, unit="s", doc="offboard-loss timeout"),
    ParamSpec("COM_OBL_RC_ACT", 0, 0, 5, INT32,
              doc="after offboard loss: 0-2 and 5 Hold (no RC here), 3 Return, 4 Land"),
    ParamSpec("COM_DISARM_LAND", 2.0, -1.0, 20.0, unit="s",
              doc="disarm this long after landing (-1: never)"),
    ParamSpec("MAV_SYS_ID", 1, 1, 250, INT32, doc="system id (read only)"),
    ParamSpec("MAV_TYPE", 2, 2, 2, INT32, doc="MAV_TYPE_QUADROTOR (read only)"),
    ParamSpec("RS_POS_KP", 1.44, 0.0, 20.0, unit="1/s^2",
              doc="refswarm position loop: horizontal position gain"),
    ParamSpec("RS_POS_KV", 2.4, 0.0, 20.0, unit="1/s",
              doc="refswarm position loop: horizontal velocity gain"),
    ParamSpec("RS_POS_KPZ", 1.0, 0.0, 20.0, unit="1/s^2",
              doc="refswarm position loop: vertical position gain (tilt budget)"),
    ParamSpec("RS_POS_KVZ", 2.0, 0.0, 20.0, unit="1/s",
              doc="refswarm position loop: vertical velocity gain (tilt budget)"),
)  # fmt: skip

READ_ONLY = frozenset({"MAV_SYS_ID", "MAV_TYPE"})


class ParamFileError(ValueError):
    """A ``.params`` file that cannot be used: the message names file, line and field."""


def encode_value(value: float, kind: int) -> float:
    """The float PARAM_VALUE carries: the value itself, or an INT32 bit-cast (bytewise)."""
    if kind == INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def decode_value(raw: float, kind: int) -> float:
    """Inverse of :func:`encode_value` (NaN payloads of an INT32 survive the bit-cast)."""
    if kind == INT32:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


class ParameterTable:
    """Current values, range-checked; listeners ``f(name, value)`` hear every change.

    ``path`` (the run directory's ``.params`` file) is rewritten after every accepted change,
    so the values of a run survive it; ``system_id`` fills the file's first column and
    ``MAV_SYS_ID``.
    """

    def __init__(self, system_id: int = 1, path: Path | None = None) -> None:
        self.specs = {s.name: s for s in PARAMETERS}
        self.names = [s.name for s in PARAMETERS]
        self.values = {s.name: float(s.default) for s in PARAMETERS}
        self.values["MAV_SYS_ID"] = float(system_id)
        self.system_id = int(system_id)
        self.path = path
        self.listeners: list[Callable[[str, float], None]] = []

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def check(self, name: str, value: float) -> str | None:
        """Why ``value`` is refused for ``name`` (None if it is acceptable)."""
        spec = self.specs.get(name)
        if spec is None:
            return f"unknown parameter {name}"
        if name in READ_ONLY and value != self.values[name]:
            return f"{name} is read only"
        if not math.isfinite(value):
            return f"{name}: not a finite number"
        if spec.kind == INT32 and value != int(value):
            return f"{name}: an integer is required"
        if not spec.minimum <= value <= spec.maximum:
            return f"{name}={value:g} outside [{spec.minimum:g}, {spec.maximum:g}]"
        return None

    def set(self, name: str, value: float) -> str | None:
        """Set ``name`` if acceptable; returns the refusal reason or None."""
        value = float(value)
        why = self.check(name, value)
        if why is not None:
            return why
        changed = value != self.values[name]
        self.values[name] = value
        if changed:
            for f in self.listeners:
                f(name, value)
            if self.path is not None:
                self.save(self.path)
        return None

    def preset(self, values: dict[str, float], source: str = "parameters") -> None:
        """Set several values; the first unusable one raises ValueError naming it."""
        for name, value in values.items():
            why = self.check(name, float(value))
            if why is not None:
                raise ValueError(f"{source}: {why}")
        for name, value in values.items():
            self.set(name, value)

    def save(self, path: Path) -> None:
        """Write every value in QGroundControl's ``.params`` format."""
        lines = [
            f"# Onboard parameters for Vehicle {self.system_id}",
            "#",
            "# Stack: PX4 Pro (refswarm)",
            "# Vehicle: Multi-Rotor",
            "#",
            "# Vehicle-Id Component-Id Name Value Type",
        ]
        for name in self.names:
            spec = self.specs[name]
            v = self.values[name]
            text = str(int(v)) if spec.kind == INT32 else f"{v:.18f}"
            lines.append(f"{self.system_id}\t1\t{name}\t{text}\t{spec.kind}")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text("\n".join(lines) + "\n")
        tmp.replace(path)


def load_params_file(path: str | Path) -> dict[str, float]:
    """Values from a QGroundControl ``.params`` file (``sys comp NAME VALUE TYPE`` per line).

    Raises :class:`ParamFileError` naming the file, line and field of the first bad entry
    (unknown name, unparsable or out-of-range value).  Lines starting with ``#`` are comments.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamFileError(f"{path}: cannot read: {exc}") from None
    table = ParameterTable()
    out: dict[str, float] = {}
    for no, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        cols = s.split()
        if len(cols) < 4:
            raise ParamFileError(f"{path}:{no}: expected 'SYS COMP NAME VALUE TYPE'")
        name, raw = cols[2], cols[3]
        if name not in table.specs:
            raise ParamFileError(f"{path}:{no}: field Name: unknown parameter {name!r}")
        try:
            value = float(raw)
        except ValueError:
            raise ParamFileError(f"{path}:{no}: field Value of {name}: {raw!r}") from None
        if name in READ_ONLY:
            continue
        why = table.check(name, value)
        if why is not None:
            raise ParamFileError(f"{path}:{no}: field Value: {why}")
        out[name] = value
    return out


class ParameterService:
    """PARAM_* protocol over a :class:`ParameterTable` (no sockets; pymavlink packing).

    ``notify`` receives ``(text, severity)`` for refusals (the endpoint's STATUSTEXT).
    """

    BATCH = 16  # PARAM_VALUE messages per call of :meth:`pending`

    def __init__(self, table: ParameterTable, mav, system_id: int, component_id: int = 1,
                 notify: Callable[[str, int], None] | None = None) -> None:  # fmt: skip
        self.table = table
        self.mav = mav
        self.sid = int(system_id)
        self.cid = int(component_id)
        self.notify = notify or (lambda text, severity: None)
        self._queue: list[tuple[int, object]] = []  # (index, reply address) of a list request

    def value_message(self, index: int):
        name = self.table.names[index]
        spec = self.table.specs[name]
        raw = encode_value(self.table.values[name], spec.kind)
        count = len(self.table.names)
        return self.mav.param_value_encode(name.encode("ascii"), raw, spec.kind, count, index)

    def handle(self, msg, addr) -> list[tuple[object, bool]]:
        """React to one PARAM_* message; returns ``(reply, to_sender)`` pairs."""
        if msg.target_system != self.sid or msg.target_component not in (0, self.cid):
            return []
        kind = msg.get_type()
        names = self.table.names
        if kind == "PARAM_REQUEST_LIST":
            # a new request restarts the list for that client (QGC re-asks on a timeout)
            self._queue = [q for q in self._queue if q[1] != addr]
            self._queue += [(i, addr) for i in range(len(names))]
            return []
        if kind == "PARAM_REQUEST_READ":
            index = int(msg.param_index)
            if index < 0:
                name = _param_name(msg.param_id)
                if name not in self.table.specs:
                    return []  # PX4 stays silent for unknown names: the client times out
                index = names.index(name)
            if index >= len(names):
                return []
            return [(self.value_message(index), True)]
        if kind == "PARAM_SET":
            name = _param_name(msg.param_id)
            if name not in self.table.specs:
                self.notify(f"Param {name} unknown", mavlink.MAV_SEVERITY_WARNING)
                return []
            spec = self.table.specs[name]
            value = decode_value(float(msg.param_value), spec.kind)
            why = self.table.set(name, value)
            if why is not None:
                self.notify(f"Param refused: {why}"[:50], mavlink.MAV_SEVERITY_WARNING)
            # accepted: the new value to everyone (PX4 broadcasts); refused: the old one
            return [(self.value_message(names.index(name)), why is not None)]
        return []

    def pending(self) -> list[tuple[object, object]]:
        """The next PARAM_VALUE messages of list requests, with their reply addresses."""
        out = []
        while self._queue and len(out) < self.BATCH:
            index, addr = self._queue.pop(0)
            out.append((self.value_message(index), addr))
        return out


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0].strip()
