"""refswarm: cooperative adaptive control of unmanned-vehicle teams that barely talk.

>>> import refswarm
>>> result = refswarm.run_mission("formation-delay", loss=0.2, duration=20)
>>> result.passed, result.metrics["comm_bytes"]
>>> one = result.vehicle(1)              # time, position, reference, desired, ... as arrays

:func:`load_mission`, :func:`run_mission` (a :class:`RunResult`), :func:`reproduce` and
:func:`list_reproductions`, :func:`list_missions`; :class:`MissionError` for bad missions.
"""

from __future__ import annotations

from pathlib import Path as _Path

# In a source checkout the subpackages are the sibling folders (agents/, comms/, dynamics/,
# missions/); an installed refswarm holds them inside this folder (pyproject's package-dir).
_here = _Path(__file__).resolve().parent
if not (_here / "missions").is_dir() and (_here.parent / "missions" / "__init__.py").is_file():
    __path__.append(str(_here.parent))  # noqa: F821 - a package's __path__

__version__ = "0.1.0"

__all__ = [
    "Mission",
    "MissionError",
    "RunResult",
    "__version__",
    "list_missions",
    "list_reproductions",
    "load_mission",
    "reproduce",
    "run_mission",
]


def __getattr__(name: str):
    """The API is imported on first use (PEP 562): ``refswarm vehicle`` and the light
    subcommands start without loading the mission builder."""
    if name in __all__ and name != "__version__":
        from refswarm import api

        return getattr(api, name)
    raise AttributeError(f"module 'refswarm' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
