"""Load a mission file: YAML with line numbers, pydantic validation, one-line errors.

Errors are :class:`MissionError` with the message ``FILE:LINE: field F: what is wrong``, where
the line comes from the YAML node marks of the offending field (or its closest parent).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml
from pydantic import ValidationError
from refswarm.missions.schema import Mission


class MissionError(ValueError):
    """A mission file that cannot be used (message names file, line and field)."""


@dataclass(frozen=True)
class MissionOrigin:
    """Where a validated mission came from: its source name, exact text and field lines."""

    source: str
    text: str
    lines: dict


def _construct(node, path: tuple, lines: dict) -> object:
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out = {}
        for knode, vnode in node.value:
            key = knode.value
            lines[path + (key,)] = knode.start_mark.line + 1
            out[key] = _construct(vnode, path + (key,), lines)
            lines[path + (key,)] = knode.start_mark.line + 1
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_construct(v, path + (i,), lines) for i, v in enumerate(node.value)]
    return _scalar(node)


def _scalar(node):
    loader = yaml.SafeLoader("")
    try:
        return loader.construct_object(node, deep=True)
    finally:
        loader.dispose()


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


def parse(text: str, source: str = "<mission>") -> tuple[Mission, dict]:
    """Validate mission text; returns the model and the (path -> line) map."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 1
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise MissionError(f"{source}:{line}: YAML syntax error: {problem}") from None
    if node is None:
        raise MissionError(f"{source}:1: the file is empty")
    lines: dict = {}
    data = _construct(node, (), lines)
    if not isinstance(data, dict):
        raise MissionError(f"{source}:1: a mission file must be a mapping of fields")
    try:
        mission = Mission.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(err["loc"])
        # pydantic appends union member names / literal tags to loc; keep the data path
        data_loc = []
        cur = data
        for part in loc:
            if isinstance(cur, dict) and part in cur:
                data_loc.append(part)
                cur = cur[part]
            elif isinstance(cur, list) and isinstance(part, int) and part < len(cur):
                data_loc.append(part)
                cur = cur[part]
            elif part == "from_" and isinstance(cur, dict) and "from" in cur:
                data_loc.append("from")
                cur = cur["from"]
        more = f" (and {len(exc.errors()) - 1} more)" if len(exc.errors()) > 1 else ""
        msg = err["msg"]
        if err["type"] == "missing":
            data_loc = (
                list(data_loc) + [loc[len(data_loc)]] if len(loc) > len(data_loc) else data_loc
            )
        raise MissionError(
            f"{source}:{line_of(lines, data_loc)}: field {field_name(data_loc)}: {msg}{more}"
        ) from None
    mission._origin = MissionOrigin(source, text, lines)
    return mission, lines


def load(path: str | Path) -> tuple[Mission, dict, str]:
    """Read and validate a mission file; returns (model, line map, text)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise MissionError(f"{p}: cannot read the mission file: {exc.strerror}") from None
    mission, lines = parse(text, str(p))
    return mission, lines, text


def error_at(source: str, lines: dict, loc, message: str) -> MissionError:
    """A semantic error (found after schema validation) at field ``loc``."""
    return MissionError(f"{source}:{line_of(lines, loc)}: field {field_name(loc)}: {message}")


__all__ = ["MissionError", "MissionOrigin", "error_at", "field_name", "line_of", "load", "parse"]
