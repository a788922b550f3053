"""The names ``refswarm reproduce`` knows, one per figure group of the dissertation.

Each chapter module defines ``EXAMPLES``: a dict from name to :class:`Example`.  Add a chapter
by appending its module to ``CHAPTER_MODULES``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

CHAPTER_MODULES = (
    "refswarm.missions.reproduce.ch2",
    "refswarm.missions.reproduce.ch3",
    "refswarm.missions.reproduce.ch5_6",
    "refswarm.missions.reproduce.ch7_9",
)


@dataclass(frozen=True)
class Example:
    """A reproducible figure group: ``run(out_dir) -> metrics`` writes PNG, CSV and JSON."""

    run: Callable[[Path], dict]
    title: str


def examples() -> dict[str, Example]:
    """All registered reproductions, in chapter order."""
    found: dict[str, Example] = {}
    for mod_name in CHAPTER_MODULES:
        found.update(importlib.import_module(mod_name).EXAMPLES)
    return found


def reproduce(name: str, out_dir: Path | None = None) -> dict:
    """Run one reproduction into ``out_dir`` (default ``runs/<name>``) and return its metrics."""
    table = examples()
    if name not in table:
        raise KeyError(name)
    out = Path(out_dir) if out_dir is not None else Path("runs") / name
    out.mkdir(parents=True, exist_ok=True)
    return table[name].run(out)
