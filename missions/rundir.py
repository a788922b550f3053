"""Run a mission file end to end and write its run directory (DESIGN.md "Outputs of a run").

``runs/<mission>-s<seed>/`` (or ``--out``) receives ``score.json``, ``telemetry.csv`` (one row
per vehicle per recorder sample: time, actual state, tracked setpoint (own reference),
desired position, control), ``decisions.json`` (every decision with its send time and the
receive/apply time and replica status per vehicle), ``figure.png`` and ``mission.yaml`` (the
exact file used, with the command-line overrides recorded in ``overrides.json``).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
from refswarm.missions.build import (
    FAILURE_PREFIX,
    Overrides,
    VehicleFailure,
    build,
    validate,
)
from refswarm.missions.loader import load
from refswarm.missions.plots import plot_run
from refswarm.missions.reproduce.output import write_metrics
from refswarm.missions.runner import RunResult, run
from refswarm.missions.scoring import score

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


def write_telemetry(path: Path, result: RunResult) -> None:
    scn = result.scenario
    rec = result.recorder
    d = scn.plan.dim
    axes = "xyz"[:d]
    cols = (
        ["t", "vehicle"]
        + [f"p{a}" for a in axes]
        + [f"v{a}" for a in axes]
        + [f"ref_{a}" for a in axes]
        + [f"des_{a}" for a in axes]
        + [f"u{a}" for a in axes]
        + ["alive"]
    )
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(",".join(cols) + "\n")
        for s, k in enumerate(rec.ticks):
            t = k * scn.plan.dt
            for j, v in enumerate(scn.vehicles):
                row = np.concatenate(
                    [rec.actual[s][j], rec.setpoint[s][j], rec.desired[s][j], rec.control[s][j]]
                )
                cells = [f"{t:.4f}", str(v.id)] + [f"{x:.6f}" for x in row]
                cells.append("1" if rec.alive[s][j] else "0")
                fh.write(",".join(cells) + "\n")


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
    write_metrics(out_dir / "score.json", sc)
    (out_dir / "mission.yaml").write_text(text)
    (out_dir / "overrides.json").write_text(json.dumps(asdict(ov), indent=2) + "\n")


def run_mission(
    mission_path: str | Path,
    out: str | Path | None = None,
    overrides: Overrides | None = None,
    progress=None,
    plot: bool = True,
    transport: str = "inproc",
    launch=None,
) -> tuple[dict, Path, RunResult]:
    """Load, build, run, score and write; returns (score, run dir, result).

    ``transport="inproc"``: every vehicle in this process; ``progress(scenario, tick, wall_s)``
    every 200 ticks.  ``transport="zenoh"``: one process per vehicle
    (:func:`refswarm.missions.launcher.run_processes` with ``launch``, a
    :class:`refswarm.missions.launcher.LaunchOptions`); ``progress(k, n_ticks, wall_s, info)`` per batch;
    ``score.json`` then also holds a ``transport`` section (frame bytes, delivery latency).
    """
    ov = overrides or Overrides()
    mission, lines, text = load(mission_path)
    validate(mission, lines, str(mission_path), ov)
    seed = mission.seed if ov.seed is None else ov.seed
    out_dir = prepare_output(run_dir(mission.name, seed, out))
    if transport == "zenoh":
        from refswarm.missions.launcher import LaunchOptions, run_processes

        opts = launch or LaunchOptions()
        if opts.log_dir is None:
            opts.log_dir = out_dir / "logs"
        result, figures = run_processes(mission_path, ov, opts, progress=progress)
        failure = process_failure(opts.log_dir, figures.get("vehicles_crashed", ()), mission.dt_ref)
        if failure is not None:
            sc = failure_score(mission.name, result.scenario.seed, failure)
            sc["transport"] = figures
            write_failure(out_dir, sc, text, ov)
            return sc, out_dir, result
    elif transport == "inproc":
        scn = build(mission, lines, str(mission_path), ov)
        hook = None if progress is None else (lambda k, wall: progress(scn, k, wall))
        try:
            result = run(scn, progress=hook)
        except VehicleFailure as exc:
            sc = failure_score(mission.name, scn.seed, exc)
            write_failure(out_dir, sc, text, ov)
            return sc, out_dir, None
        figures = None
    else:
        raise ValueError(f"unknown transport {transport!r}")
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
        if interrupted:
            sc["passed"] = False
            sc["interrupted"] = True
            plot = False  # exit promptly: the telemetry is written, the figure can wait
        sc["transport"] = figures
    write_run(out_dir, sc, log, text, ov, result, plot)
    return sc, out_dir, result


__all__ = [
    "LIBRARY",
    "OutputError",
    "bundled",
    "failure_score",
    "prepare_output",
    "resolve",
    "run_dir",
    "run_mission",
    "write_run",
    "write_telemetry",
]
