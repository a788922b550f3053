"""One scored mission run, as the sweep, the pytest plugin and ``run --animate`` use it.

This is the only place where those campaign tools call the mission runner, so that they follow
the public :func:`refswarm.run_mission`, as ``refswarm run`` does: same score.json, same run
directory.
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
    import refswarm

    res = refswarm.run_mission(
        mission_path,
        seed=imp.seed,
        delay=imp.delay_s,
        jitter=imp.jitter_s,
        loss=imp.loss,
        duration=imp.duration_s,
        transport=transport,
    )
    res.save(out_dir, plot=plot)
    return res.score


def failed_criteria(score: dict) -> list[tuple[str, object, str]]:
    """``(criterion, value, limit)`` of every criterion the run did not meet."""
    return [
        (name, c.get("value"), c.get("limit"))
        for name, c in score.get("criteria", {}).items()
        if not c.get("passed")
    ]


__all__ = ["Impairments", "failed_criteria", "run_once"]
