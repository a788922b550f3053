"""A run's telemetry as arrays (one row per vehicle per recorder sample) and as ``telemetry.csv``.

The same rows for both transports: time, vehicle id, actual position and velocity, the tracked
setpoint (the vehicle's own reference), the desired position, the control, and whether the
vehicle was alive.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from refswarm.missions.reproduce.output import replacing
from refswarm.missions.runner import RunResult

# array name -> CSV column prefix (one column per axis)
_VECTORS = (
    ("position", "p"),
    ("velocity", "v"),
    ("reference", "ref_"),
    ("desired", "des_"),
    ("control", "u"),
)


def telemetry_arrays(result: RunResult) -> dict[str, np.ndarray]:
    """``{"t", "vehicle", "position", "velocity", "reference", "desired", "control", "alive"}``.

    Long format, sample-major: row ``s * n + j`` is vehicle ``j`` (in team order) at sample
    ``s``; vectors are ``(rows, dim)`` arrays, ``t`` in seconds, ``alive`` boolean.
    """
    scn, rec = result.scenario, result.recorder
    d, n, s = scn.plan.dim, len(scn.vehicles), len(rec.ticks)
    ids = np.array([v.id for v in scn.vehicles], dtype=np.int64)
    actual = np.asarray(rec.actual, dtype=float).reshape(s, n, -1)
    out = {
        "t": np.repeat(np.asarray(rec.ticks, dtype=float) * scn.plan.dt, n),
        "vehicle": np.tile(ids, s),
        "position": actual[:, :, :d].reshape(s * n, d),
        "velocity": actual[:, :, d : 2 * d].reshape(s * n, d),
        "reference": np.asarray(rec.setpoint, dtype=float).reshape(s * n, d),
        "desired": np.asarray(rec.desired, dtype=float).reshape(s * n, d),
        "control": np.asarray(rec.control, dtype=float).reshape(s * n, d),
        "alive": np.asarray(rec.alive, dtype=bool).reshape(s * n),
    }
    return out


def write_telemetry(path: Path, result: RunResult) -> None:
    """``telemetry.csv``: the arrays of :func:`telemetry_arrays`, one column per axis."""
    tel = telemetry_arrays(result)
    d = result.scenario.plan.dim
    axes = "xyz"[:d]
    cols = ["t", "vehicle"] + [f"{pre}{a}" for _, pre in _VECTORS for a in axes] + ["alive"]
    block = np.concatenate([tel[name] for name, _ in _VECTORS], axis=1)
    with replacing(path) as fh:
        fh.write(",".join(cols) + "\n")
        for t, vid, row, alive in zip(tel["t"], tel["vehicle"], block, tel["alive"], strict=True):
            cells = [f"{t:.4f}", str(vid)] + [f"{x:.6f}" for x in row]
            cells.append("1" if alive else "0")
            fh.write(",".join(cells) + "\n")


__all__ = ["telemetry_arrays", "write_telemetry"]
