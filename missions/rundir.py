"""Run a mission file end to end and write its run directory (DESIGN.md "Outputs of a run").

``runs/<mission>-s<seed>/`` (or ``--out``) receives ``score.json``, ``telemetry.csv`` (one row
per vehicle per recorder sample: time, actual state, tracked setpoint (own reference),
desired position, control), ``decisions.json`` (every decision with its send time and the
receive/apply time and replica status per vehicle), ``figure.png`` and ``mission.yaml`` (the
exact file used, with the command-line overrides recorded in ``overrides.json``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import yaml
from refswarm.missions.build import Overrides, build
from refswarm.missions.loader import MissionOrigin, load, parse
from refswarm.missions.plots import plot_run
from refswarm.missions.reproduce.output import write_metrics
from refswarm.missions.runner import RunResult, run
from refswarm.missions.schema import Mission
from refswarm.missions.scoring import score
from refswarm.missions.telemetry import write_telemetry

LIBRARY = Path(__file__).parent / "library"


def resolve(name_or_path: str) -> Path:
    """A mission path, or the name of a bundled mission (``target-detection``)."""
    p = Path(name_or_path)
    if p.exists() or p.suffix in (".yaml", ".yml"):
        return p
    cand = LIBRARY / f"{name_or_path}.yaml"
    return cand if cand.exists() else p


def bundled() -> list[Path]:
    return sorted(LIBRARY.glob("*.yaml"))


def write_run(
    out_dir: Path, sc: dict, log: dict, text: str, ov: Overrides, result: RunResult, plot: bool
) -> None:
    """The run directory's files (the same for every transport)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_metrics(out_dir / "score.json", sc)
    write_metrics(out_dir / "decisions.json", log)
    (out_dir / "mission.yaml").write_text(text)
    (out_dir / "overrides.json").write_text(json.dumps(asdict(ov), indent=2) + "\n")
    write_telemetry(out_dir / "telemetry.csv", result)
    if plot and len(result.recorder.ticks) > 1:
        plot_run(result, out_dir / "figure.png", log["decisions"])


def simulate(
    mission: Mission,
    overrides: Overrides | None = None,
    progress: Callable[[dict], None] | None = None,
    transport: str = "inproc",
    launch=None,
    work_dir: Path | None = None,
) -> tuple[dict, dict, RunResult]:
    """Build, run and score a loaded mission; returns (score, decision log, result).

    ``transport="inproc"``: every vehicle in this process.  ``transport="zenoh"``: one process
    per vehicle (:func:`refswarm.missions.launcher.run_processes` with ``launch``, a
    :class:`refswarm.missions.launcher.LaunchOptions`); the vehicles read the mission file
    (written to ``work_dir`` when the mission did not come from a file) and log to
    ``work_dir/logs``; ``score.json`` then also holds a ``transport`` section (frame bytes,
    delivery latency).  ``progress(info)`` gets the same fields on both transports:
    ``t``, ``duration`` (simulated s), ``wall`` (s), ``fraction`` and ``messages`` (team
    messages sent so far).
    """
    ov = overrides or Overrides()
    origin = origin_of(mission)
    if transport == "zenoh":
        from refswarm.missions.launcher import LaunchOptions, run_processes

        opts = launch or LaunchOptions()
        path = Path(origin.source)
        if not path.is_file() or path.read_text() != origin.text:
            if work_dir is None:
                raise ValueError("transport='zenoh' needs a work_dir for a mission not on disk")
            work_dir.mkdir(parents=True, exist_ok=True)
            path = work_dir / "mission.yaml"
            path.write_text(origin.text)
        if opts.log_dir is None and work_dir is not None:
            opts.log_dir = work_dir / "logs"
        dt = mission.dt_ref
        hook = None
        if progress is not None:

            def hook(k, n, wall, info):
                progress(_info(k * dt, n * dt, wall, info.get("published", 0)))

        result, figures = run_processes(path, ov, opts, progress=hook)
    elif transport == "inproc":
        scn = build(mission, origin.lines, origin.source, ov)
        hook = None
        if progress is not None:
            dt, n = scn.plan.dt, scn.n_ticks

            def hook(k, wall):
                progress(_info(k * dt, n * dt, wall, scn.transport.stats.messages))

        result = run(scn, progress=hook)
        figures = None
    else:
        raise ValueError(f"unknown transport {transport!r} (inproc or zenoh)")
    interrupted = bool(figures and figures.get("interrupted"))
    if interrupted and len(result.recorder.ticks) < 2:
        sc = {
            "mission": mission.name,
            "seed": result.scenario.seed,
            "passed": False,
            "score": 0.0,
            "criteria": {},
            "metrics": {},
        }
        log = {"decisions": []}
    else:
        sc, log = score(result)
    if figures is not None:
        from refswarm.missions.launcher import mark_uncollected

        mark_uncollected(sc, log, figures)
        if interrupted:
            sc["passed"] = False
            sc["interrupted"] = True
        sc["transport"] = figures
    return sc, log, result


def _info(t: float, duration: float, wall: float, messages: int) -> dict:
    return {
        "t": t,
        "duration": duration,
        "wall": wall,
        "fraction": t / duration if duration > 0 else 1.0,
        "messages": int(messages),
    }


def origin_of(mission: Mission) -> MissionOrigin:
    """The file, text and line map a mission was loaded from (a re-serialisation if none)."""
    origin = getattr(mission, "_origin", None)
    if origin is None:
        text = yaml.safe_dump(mission.model_dump(mode="json", by_alias=True), sort_keys=False)
        origin = parse(text, "<mission>")[0]._origin
        mission._origin = origin
    return origin


def run_mission(
    mission_path: str | Path,
    out: str | Path | None = None,
    overrides: Overrides | None = None,
    progress=None,
    plot: bool = True,
    transport: str = "inproc",
    launch=None,
) -> tuple[dict, Path, RunResult]:
    """Load, run, score and write the run directory; returns (score, run dir, result).

    The command line and :func:`refswarm.run_mission` both come here through
    :func:`simulate` and :func:`write_run`.
    """
    ov = overrides or Overrides()
    mission, _, _ = load(mission_path)
    out_dir = Path(out) if out else default_out(mission, ov)
    sc, log, result = simulate(mission, ov, progress, transport, launch, work_dir=out_dir)
    if sc.get("interrupted"):
        plot = False  # exit promptly: the telemetry is written, the figure can wait
    write_run(out_dir, sc, log, origin_of(mission).text, ov, result, plot)
    return sc, out_dir, result


def default_out(mission: Mission, ov: Overrides) -> Path:
    """``runs/<mission>-s<seed>``."""
    seed = mission.seed if ov.seed is None else ov.seed
    return Path("runs") / f"{mission.name}-s{seed}"


__all__ = [
    "LIBRARY",
    "bundled",
    "default_out",
    "origin_of",
    "resolve",
    "run_mission",
    "simulate",
    "write_run",
    "write_telemetry",
]
