"""Load a mission file: bounded YAML with line numbers, pydantic validation, one-line errors.

Errors are :class:`MissionError` with the message ``FILE:LINE: field F: what is wrong``, where
the line is the line of the offending value (or, for a missing field, of its parent).

The reader is built for files nobody has checked: it reads at most :data:`MAX_BYTES`, accepts
UTF-8 only (a UTF-8 byte-order mark is skipped; UTF-16/32, NUL bytes and invalid bytes are
refused with their line), and builds the data from the YAML *event* stream without recursion,
so that nesting deeper than :data:`MAX_DEPTH`, a collection longer than :data:`MAX_ITEMS`, more
than :data:`MAX_NODES` values in all, an alias (``*name``: mission files need none, and
refusing them rules out alias bombs), a duplicate key or a non-standard tag
(``!!python/object``) stop the reading at the offending line, in time and memory bounded by the
file size.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml
from pydantic import ValidationError

from refswarm.missions.schema import Mission

#: Largest mission file read, bytes (the bundled ones are below 8 KiB).
MAX_BYTES = 1 << 20
#: Deepest nesting of lists and mappings (a mission needs 7).
MAX_DEPTH = 24
#: Longest list or mapping (the schema's own limits, e.g. 1000 obstacles, are tighter).
MAX_ITEMS = 2_000
#: Most values (scalars, lists, mappings) in one file (a 255-vehicle mission with 1000
#: obstacles and 1000 waypoints holds about 10 000).
MAX_NODES = 20_000

_BOMS = (
    (b"\xff\xfe\x00\x00", "UTF-32"),
    (b"\x00\x00\xfe\xff", "UTF-32"),
    (b"\xff\xfe", "UTF-16"),
    (b"\xfe\xff", "UTF-16"),
)
_STD_TAGS = (None, "!", "tag:yaml.org,2002:seq", "tag:yaml.org,2002:map")
_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_PLAIN = {
    f"tag:yaml.org,2002:{name}": yaml.SafeLoader.yaml_constructors[f"tag:yaml.org,2002:{name}"]
    for name in ("int", "float", "str", "bool", "null")
}


class MissionError(ValueError):
    """A mission file that cannot be used (message names file, line and field)."""


@dataclass(frozen=True)
class MissionOrigin:
    """Where a validated mission came from: its source name, exact text and field lines."""

    source: str
    text: str
    lines: dict


def dump_yaml(data: dict) -> str:
    """Mission text for a mapping (no anchors or aliases: :func:`parse` refuses them)."""

    class _Plain(yaml.SafeDumper):
        def ignore_aliases(self, data) -> bool:
            return True

    return yaml.dump(data, Dumper=_Plain, sort_keys=False)


def field_name(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def line_of(lines: dict, loc) -> int:
    loc = tuple(loc)
    while loc:
        if loc in lines:
            return lines[loc]
        loc = loc[:-1]
    return lines.get((), 1)


def decode(raw: bytes, source: str) -> str:
    """Mission text from the file's bytes: UTF-8 (optional BOM), no NUL, else MissionError."""
    for bom, name in _BOMS:
        if raw.startswith(bom):
            raise MissionError(f"{source}:1: the file is {name}-encoded; save it as UTF-8")
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    nul = raw.find(b"\0")
    if nul >= 0:
        line = raw.count(b"\n", 0, nul) + 1
        raise MissionError(f"{source}:{line}: not a text file (NUL byte at offset {nul})")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise MissionError(
            f"{source}:{line}: not UTF-8 (byte 0x{raw[exc.start]:02x} at offset {exc.start})"
        ) from None


class _Reader:
    """Builds plain data and the (path -> line) map from YAML events, iteratively."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.lines: dict = {}
        self.nodes = 0
        self.constructor = yaml.SafeLoader("")

    def fail(self, mark, message: str) -> MissionError:
        return MissionError(f"{self.source}:{mark.line + 1}: {message}")

    def scalar(self, ev) -> object:
        tag = ev.tag
        if tag is None or tag == "!":
            tag = self.constructor.resolve(yaml.ScalarNode, ev.value, ev.implicit)
        node = yaml.ScalarNode(tag, ev.value, ev.start_mark, ev.end_mark, style=ev.style)
        try:
            plain = _PLAIN.get(tag)
            if plain is not None:  # the common tags, without construct_object's bookkeeping
                return plain(self.constructor, node)
            return self.constructor.construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise self.fail(ev.start_mark, f"bad value {ev.value[:40]!r}: {problem}") from None
        except (ValueError, OverflowError) as exc:  # e.g. an int of more than 4300 digits
            reason = str(exc).split(";")[0]
            raise self.fail(ev.start_mark, f"bad value {ev.value[:40]!r}: {reason}") from None

    def read(self, text: str) -> object:
        # stack entries: [container, path, pending key (mappings), keys seen (mappings)]
        stack: list[list] = []
        root: list = []
        for ev in yaml.parse(text, Loader=_Loader):
            if isinstance(ev, (yaml.StreamStartEvent, yaml.StreamEndEvent)):
                continue
            if isinstance(ev, yaml.DocumentStartEvent):
                if root:
                    raise self.fail(ev.start_mark, "a mission file holds one YAML document")
                continue
            if isinstance(ev, yaml.DocumentEndEvent):
                continue
            if isinstance(ev, yaml.AliasEvent):
                raise self.fail(ev.start_mark, f"YAML aliases (*{ev.anchor}) are not allowed")
            if isinstance(ev, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                value = stack.pop()[0]
                self._place(stack, root, value, ev, None)
                continue
            self.nodes += 1
            if self.nodes > MAX_NODES:
                raise self.fail(ev.start_mark, f"more than {MAX_NODES} values in the file")
            if isinstance(ev, yaml.ScalarEvent):
                if stack and isinstance(stack[-1][0], dict) and stack[-1][2] is None:
                    self._key(stack[-1], ev)
                    continue
                self._place(stack, root, self.scalar(ev), ev, ev.start_mark.line + 1)
                continue
            # a list or a mapping starts
            if ev.tag not in _STD_TAGS:
                raise self.fail(ev.start_mark, f"tag {ev.tag!r} is not allowed")
            if stack and isinstance(stack[-1][0], dict) and stack[-1][2] is None:
                raise self.fail(ev.start_mark, "a key must be a plain value, not a list or mapping")
            if len(stack) >= MAX_DEPTH:
                raise self.fail(ev.start_mark, f"nested deeper than {MAX_DEPTH} levels")
            path = self._child_path(stack)
            self.lines.setdefault(path, ev.start_mark.line + 1)
            container = [] if isinstance(ev, yaml.SequenceStartEvent) else {}
            stack.append([container, path, None, set()])
        if not root:
            return None
        return root[0]

    def _key(self, entry: list, ev) -> None:
        key = ev.value
        if key in entry[3]:
            raise self.fail(ev.start_mark, f"field {field_name(entry[1] + (key,))}: duplicate key")
        entry[3].add(key)
        entry[2] = key
        # a collection value is reported at its key's line, a plain value at its own line
        self.lines[entry[1] + (key,)] = ev.start_mark.line + 1

    @staticmethod
    def _child_path(stack: list) -> tuple:
        if not stack:
            return ()
        parent, path, key, _ = stack[-1]
        return path + ((len(parent),) if isinstance(parent, list) else (key,))

    def _place(self, stack: list, root: list, value, ev, line: int | None) -> None:
        if not stack:
            root.append(value)
            return
        entry = stack[-1]
        parent = entry[0]
        if len(parent) >= MAX_ITEMS:
            raise self.fail(
                ev.start_mark, f"field {field_name(entry[1])}: more than {MAX_ITEMS} items"
            )
        if isinstance(parent, list):
            if line is not None:
                self.lines[entry[1] + (len(parent),)] = line
            parent.append(value)
        else:
            if line is not None:
                self.lines[entry[1] + (entry[2],)] = line
            parent[entry[2]] = value
            entry[2] = None


def read_yaml(text: str, source: str = "<mission>") -> tuple[object, dict]:
    """The plain data of mission text and its (path -> line) map, within the limits above."""
    reader = _Reader(source)
    try:
        data = reader.read(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        if mark is None and isinstance(exc, yaml.reader.ReaderError):
            line = text.count("\n", 0, exc.position) + 1
            char = exc.character if isinstance(exc.character, int) else ord(exc.character)
            raise MissionError(
                f"{source}:{line}: unprintable character U+{char:04X} in the file"
            ) from None
        line = mark.line + 1 if mark is not None else 1
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise MissionError(f"{source}:{line}: YAML syntax error: {problem}") from None
    finally:
        reader.constructor.dispose()
    return data, reader.lines


def _data_loc(data, loc) -> list:
    """The part of a pydantic error location that is a path in the data (pydantic appends
    union member names and discriminator tags)."""
    out: list = []
    cur = data
    for part in loc:
        if isinstance(cur, dict) and part in cur:
            out.append(part)
            cur = cur[part]
        elif isinstance(cur, list) and isinstance(part, int) and part < len(cur):
            out.append(part)
            cur = cur[part]
        elif part == "from_" and isinstance(cur, dict) and "from" in cur:
            out.append("from")
            cur = cur["from"]
    return out


def parse(text: str, source: str = "<mission>") -> tuple[Mission, dict]:
    """Validate mission text; returns the model and the (path -> line) map."""
    data, lines = read_yaml(text, source)
    if data is None:
        raise MissionError(f"{source}:1: the file is empty")
    if not isinstance(data, dict):
        raise MissionError(f"{source}:1: a mission file must be a mapping of fields")
    try:
        mission = Mission.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors()
        err = errors[0]
        loc = tuple(err["loc"])
        data_loc = _data_loc(data, loc)
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        msg = err["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        if err["type"] == "missing" and len(loc) > len(data_loc):
            data_loc = list(data_loc) + [loc[-1]]  # past union member names and tags
        elif err["type"] == "union_tag_invalid":
            data_loc = list(data_loc) + ["type"]
        raise MissionError(
            f"{source}:{line_of(lines, data_loc)}: field {field_name(data_loc)}: {msg}{more}"
        ) from None
    mission._origin = MissionOrigin(source, text, lines)
    return mission, lines


def read_text(path: str | Path) -> str:
    """The text of a mission file: at most :data:`MAX_BYTES`, UTF-8, else MissionError."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            raw = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise MissionError(f"{p}: cannot read the mission file: {exc.strerror}") from None
    if len(raw) > MAX_BYTES:
        raise MissionError(
            f"{p}: the file is larger than {MAX_BYTES // 1024} KiB (the limit of a mission file)"
        )
    return decode(raw, str(p))


def load(path: str | Path) -> tuple[Mission, dict, str]:
    """Read and validate a mission file; returns (model, line map, text)."""
    text = read_text(path)
    mission, lines = parse(text, str(path))
    return mission, lines, text


def error_at(source: str, lines: dict, loc, message: str) -> MissionError:
    """A semantic error (found after schema validation) at field ``loc``."""
    return MissionError(f"{source}:{line_of(lines, loc)}: field {field_name(loc)}: {message}")


__all__ = [
    "MAX_BYTES",
    "MAX_DEPTH",
    "MAX_ITEMS",
    "MAX_NODES",
    "MissionError",
    "MissionOrigin",
    "decode",
    "dump_yaml",
    "error_at",
    "field_name",
    "line_of",
    "load",
    "parse",
    "read_text",
    "read_yaml",
]
