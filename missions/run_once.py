"""One scored mission run, as the sweep, the pytest plugin and ``run --animate`` use it.

This is the only place where those campaign tools call the mission runner, so that they follow
whatever :func:`refswarm.missions.rundir.run_mission` (or the public ``refswarm.run_mission``)
does for a single ``refswarm run``: same score.json, same run directory.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Impairments:
    """Values that replace the mission file's own (``None``: keep the file's value)."""

    seed: int | None = None
    delay_s: float | None = None
    jitter_s: float | None = None
    loss: float | None = None
    duration_s: float | None = None


def run_once(
    mission_path: str | Path,
    out_dir: str | Path,
    imp: Impairments = Impairments(),
    *,
    plot: bool = False,
    transport: str = "inproc",
) -> dict:
    """Run, score and write ``out_dir`` (score.json, telemetry.csv, decisions.json, ...).

    Returns the score.json dictionary (``passed``, ``score``, ``criteria``, ``metrics``).
    """
    from refswarm.missions.build import Overrides
    from refswarm.missions.rundir import run_mission

    ov = Overrides(
        seed=imp.seed,
        delay_s=imp.delay_s,
        jitter_s=imp.jitter_s,
        loss=imp.loss,
        duration_s=imp.duration_s,
    )
    sc, _, _ = run_mission(mission_path, out_dir, ov, plot=plot, transport=transport)
    return sc


def failed_criteria(score: dict) -> list[tuple[str, object, str]]:
    """``(criterion, value, limit)`` of every criterion the run did not meet."""
    return [
        (name, c.get("value"), c.get("limit"))
        for name, c in score.get("criteria", {}).items()
        if not c.get("passed")
    ]


__all__ = ["Impairments", "failed_criteria", "run_once"]
