"""refswarm: cooperative adaptive control of unmanned-vehicle teams that barely talk."""

from __future__ import annotations

from pathlib import Path as _Path

# In a source checkout the subpackages are the sibling folders (agents/, comms/, dynamics/,
# missions/); an installed refswarm holds them inside this folder (pyproject's package-dir).
_here = _Path(__file__).resolve().parent
if not (_here / "missions").is_dir() and (_here.parent / "missions" / "__init__.py").is_file():
    __path__.append(str(_here.parent))  # noqa: F821 - a package's __path__

__version__ = "0.1.0"
