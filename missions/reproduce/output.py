"""Writing a reproduction's outputs: ``trajectory.csv``, ``metrics.json`` and the figure."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

import numpy as np


@contextmanager
def replacing(path: Path) -> Iterator:
    """A text file that replaces ``path`` only once it is complete (write, flush, rename).

    An exception or a signal while writing leaves the previous file, or none, never a
    truncated one (``score.json`` is read by sweeps, CI jobs and the launcher's tests)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")  # the usual permissions
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            yield fh
        os.replace(tmp, path)
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Write equal-or-shorter columns side by side; shorter ones are padded with empty cells.

    A ``_b`` comparison run that diverged early is therefore shorter than the main run.
    """
    names = list(columns)
    arrays = [np.asarray(columns[k], dtype=float).ravel() for k in names]
    rows = max(a.size for a in arrays)
    with replacing(path) as fh:
        fh.write(",".join(names) + "\n")
        for i in range(rows):
            cells = [repr(float(a[i])) if i < a.size else "" for a in arrays]
            fh.write(",".join(cells) + "\n")


def _clean(value):
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def write_metrics(path: Path, metrics: dict) -> None:
    """Write ``metrics`` as JSON (non-finite numbers become null), all or nothing."""
    text = json.dumps(_clean(metrics), indent=2, sort_keys=True) + "\n"
    with replacing(path) as fh:
        fh.write(text)


def figure():
    """A matplotlib ``pyplot`` on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def columns_of(prefix: str, arr: np.ndarray, suffix: str = "") -> dict[str, np.ndarray]:
    """``{prefix1: arr[:, 0], prefix2: arr[:, 1], ...}`` with an optional suffix (``_b``)."""
    arr = np.atleast_2d(np.asarray(arr, dtype=float))
    return {f"{prefix}{i + 1}{suffix}": arr[:, i] for i in range(arr.shape[1])}
