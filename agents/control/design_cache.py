"""A directory of solved designs (CARE (2.7), the Riccati-like equation of Lemma 7.3.1), so that
a design is solved once per team and every vehicle receives the same bits.

When ``REFSWARM_DESIGNS`` names a directory, :func:`cached` returns the arrays a process stored
there for the same inputs and solver versions, or solves and stores them (atomically).  The
launcher solves every vehicle's design before it starts the vehicle processes
(``refswarm.missions.launcher.prepare_designs``), so a vehicle never imports python-control,
matplotlib or SciPy's solvers.  Without the variable, :func:`cached` just solves.
"""

from __future__ import annotations

import hashlib
import os
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: Environment variable naming the directory of solved designs.
DESIGNS_ENV = "REFSWARM_DESIGNS"


def design_key(name: str, *arrays: np.ndarray) -> str:
    """Digest of the design's name, inputs and the solvers' versions (a stored file's name)."""
    from importlib.metadata import PackageNotFoundError, version

    h = hashlib.sha256(name.encode())
    for a in arrays:
        a = np.ascontiguousarray(a, dtype=float)
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    for pkg in ("control", "scipy", "numpy"):
        try:
            h.update(f"{pkg} {version(pkg)};".encode())
        except PackageNotFoundError:
            h.update(f"{pkg} none;".encode())
    return h.hexdigest()[:24]


def cached(
    name: str, arrays: tuple[np.ndarray, ...], solve: Callable[[], dict[str, np.ndarray]]
) -> dict[str, np.ndarray]:
    """``solve()`` (a dict of arrays), read from / stored into the ``REFSWARM_DESIGNS`` directory."""
    directory = os.environ.get(DESIGNS_ENV)
    if not directory:
        return solve()
    path = Path(directory) / f"{name}-{design_key(name, *arrays)}.npz"
    try:
        with np.load(path) as f:
            return {k: f[k].copy() for k in f.files}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        pass  # absent or unreadable: solve again (and replace it)
    out = solve()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(tmp, **out)
        os.replace(tmp, path)  # atomic: a reader sees all or nothing
    except OSError:
        pass  # an unwritable directory only costs the next process the solve
    return out


__all__ = ["DESIGNS_ENV", "cached", "design_key"]
