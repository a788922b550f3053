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

from refswarm.missions.build import (
    FAILURE_PREFIX,
    Overrides,
    VehicleFailure,
    build,
    validate,
)
from refswarm.missions.lifetime import signals_deferred
from refswarm.missions.loader import MissionOrigin, dump_yaml, load, parse
from refswarm.missions.reproduce.output import write_metrics
from refswarm.missions.runner import RunResult, run
from refswarm.missions.schema import Mission
from refswarm.missions.scoring import score
from refswarm.missions.telemetry import write_telemetry

LIBRARY = Path(__file__).parent / "library"
RUNS = Path("runs")
PROBE = ".refswarm-write-probe"


class OutputError(ValueError):
    """The output directory cannot be used (reported before the simulation starts)."""


def run_dir(name: str, seed: int, out: str | Path | None = None) -> Path:
    """``out``, or ``runs/<name>-s<seed>/``, which never leaves ``runs/`` (the name is a slug;
    this is checked again here, since the run directory is written to)."""
    if out:
        return Path(out)
    path = RUNS / f"{name}-s{seed}"
    if path.parent != RUNS or not path.resolve().is_relative_to(RUNS.resolve()):
        raise OutputError(f"mission name {name!r} would leave {RUNS}/")
    return path


def prepare_output(out_dir: Path) -> Path:
    """Create ``out_dir`` and write (then remove) a probe file in it: an unusable ``--out``
    fails here, before the simulation, not after it."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"--out {out_dir}: exists and is not a directory") from None
    except NotADirectoryError:
        raise OutputError(f"--out {out_dir}: a parent of it is a file, not a directory") from None
    except OSError as exc:
        raise OutputError(f"--out {out_dir}: cannot create it ({exc.strerror})") from None
    if not out_dir.is_dir():
        raise OutputError(f"--out {out_dir}: not a directory")
    probe = out_dir / PROBE
    try:
        probe.write_bytes(b"refswarm")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"--out {out_dir}: cannot write in it ({exc.strerror})") from None
    return out_dir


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
    with signals_deferred():  # a Ctrl-C here ends the program once the files are whole
        write_metrics(out_dir / "score.json", sc)
        write_metrics(out_dir / "decisions.json", log)
        (out_dir / "mission.yaml").write_text(text)
        (out_dir / "overrides.json").write_text(json.dumps(asdict(ov), indent=2) + "\n")
        write_telemetry(out_dir / "telemetry.csv", result)
    if plot and len(result.recorder.ticks) > 1:
        from refswarm.missions.plots import plot_run  # matplotlib: only when there is a figure

        plot_run(result, out_dir / "figure.png", log["decisions"])


def failure_score(name: str, seed: int, exc: VehicleFailure) -> dict:
    """score.json of a run that a vehicle's failure stopped (exit code 1)."""
    return {
        "mission": name,
        "seed": seed,
        "passed": False,
        "score": 0.0,
        "criteria": {},
        "metrics": {},
        "failure": {
            "vehicle": exc.vehicle,
            "tick": exc.tick,
            "t_s": exc.t_s,
            "reason": exc.reason,
        },
    }


def process_failure(log_dir: Path, crashed, dt: float) -> VehicleFailure | None:
    """The earliest mission failure that a crashed vehicle process logged (None if none did:
    a process that was killed or lost its link is a lost vehicle, not a failed mission)."""
    import re

    pattern = re.compile(
        re.escape(FAILURE_PREFIX) + r"vehicle (\d+) failed at t = ([0-9.e+-]+) s: (.*)$"
    )
    found = []
    for vid in crashed:
        try:
            lines = (Path(log_dir) / f"vehicle-{vid}.log").read_text(errors="replace").splitlines()
        except OSError:
            continue
        for line in lines:
            m = pattern.match(line)
            if m:
                t_s = float(m.group(2))
                found.append(VehicleFailure(int(m.group(1)), round(t_s / dt), t_s, m.group(3)))
    return min(found, key=lambda f: (f.t_s, f.vehicle)) if found else None


def write_failure(out_dir: Path, sc: dict, text: str, ov: Overrides) -> None:
    with signals_deferred():
        write_metrics(out_dir / "score.json", sc)
        (out_dir / "mission.yaml").write_text(text)
        (out_dir / "overrides.json").write_text(json.dumps(asdict(ov), indent=2) + "\n")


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
    validate(mission, origin.lines, origin.source, ov)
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
        crashed = figures.get("vehicles_crashed", ())
        failure = process_failure(opts.log_dir, crashed, mission.dt_ref) if crashed else None
        if failure is not None:
            sc = failure_score(mission.name, result.scenario.seed, failure)
            sc["transport"] = figures
            return sc, {"decisions": []}, result
    elif transport == "inproc":
        scn = build(mission, origin.lines, origin.source, ov)
        hook = None
        if progress is not None:
            dt, n = scn.plan.dt, scn.n_ticks

            def hook(k, wall):
                progress(_info(k * dt, n * dt, wall, scn.transport.stats.messages))

        try:
            result = run(scn, progress=hook)
        except VehicleFailure as exc:
            return failure_score(mission.name, scn.seed, exc), {"decisions": []}, None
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
        text = dump_yaml(mission.model_dump(mode="json", by_alias=True, exclude_unset=True))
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
    seed = mission.seed if ov.seed is None else ov.seed
    out_dir = prepare_output(run_dir(mission.name, seed, out))
    sc, log, result = simulate(mission, ov, progress, transport, launch, work_dir=out_dir)
    save_run(out_dir, sc, log, origin_of(mission).text, ov, result, plot)
    return sc, out_dir, result


def save_run(
    out_dir: Path, sc: dict, log: dict, text: str, ov: Overrides, result, plot: bool = True
) -> None:
    """The run directory of a finished, interrupted or failed run."""
    if sc.get("failure"):
        write_failure(out_dir, sc, text, ov)
    else:  # an interrupted run exits promptly: the telemetry is written, the figure can wait
        write_run(out_dir, sc, log, text, ov, result, plot and not sc.get("interrupted"))


__all__ = [
    "LIBRARY",
    "OutputError",
    "bundled",
    "failure_score",
    "origin_of",
    "prepare_output",
    "resolve",
    "run_dir",
    "run_mission",
    "save_run",
    "simulate",
    "write_failure",
    "write_run",
    "write_telemetry",
]
