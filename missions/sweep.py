"""``refswarm sweep``: many scored runs over missions x seeds x impairments x mission overrides.

A sweep is a list of *runs*, each a full ``refswarm run`` (in-process transport by default) with
its own parameters.  They execute on a local process pool or on a Dask cluster
(:mod:`refswarm.missions.sweep_exec`) and land in one sweep directory:

``runs.csv``
    one row per run: its parameters, status (passed / failed / error), exit code, the failed
    criteria, the error of a crashed run and every score metric except the wall-clock ones, so
    that the same sweep gives the same bytes on any machine, pool or cluster (``timings.csv``
    holds the wall-clock figures).  A row is written, flushed and synced as soon as its run
    ends, so an interrupted sweep leaves only complete rows; ``--resume`` skips them.
``runs/<key>/``
    the run directories (``--keep all``, or only the failing ones: ``--keep failed``).
``summary.md``, ``junit.xml``, ``heatmap.png``, ``metrics.png``
    :mod:`refswarm.missions.sweep_report`.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import os
import shutil
import socket
import tempfile
import time
import zipfile
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

#: Impairment axes in the order of the ``runs.csv`` columns (``None``: the mission's own value).
AXES = ("seed", "delay_s", "jitter_s", "loss", "burst_loss", "duration_s")
STATUSES = ("passed", "failed", "error")


class SweepError(ValueError):
    """A sweep that cannot start (bad option, unknown mission, bad ``--set`` path)."""


def metric_columns() -> list[str]:
    """Every metric of score.json that is the same for the same parameters (no wall clock)."""
    from refswarm.missions.scoring import EXTRA_KEYS, METRIC_KEYS, WALL_CLOCK_KEYS

    return [k for k in (*METRIC_KEYS, *EXTRA_KEYS) if k not in WALL_CLOCK_KEYS]


# ----------------------------------------------------------------------------- parsing values
def parse_values(text: str, what: str, kind: type = float) -> tuple:
    """``"0,0.2,0.4"`` or ``"0:0.4:0.1"`` (start:stop:step, stop included) -> a tuple.

    Integers (``kind=int``) also take ``"1-40"``.
    """
    out: list = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            raise SweepError(f"{what}: empty value in {text!r}")
        try:
            if kind is int and "-" in part[1:]:
                lo, hi = part.split("-", 1) if part[0] != "-" else (part, part)
                out.extend(range(int(lo), int(hi) + 1))
            elif ":" in part:
                start, stop, step = (float(x) for x in part.split(":"))
                if step <= 0:
                    raise SweepError(f"{what}: the step of {part!r} must be positive")
                n = int(round((stop - start) / step))
                out.extend(kind(round(start + i * step, 12)) for i in range(n + 1))
            else:
                out.append(kind(part))
        except ValueError:
            raise SweepError(f"{what}: cannot read {part!r} as a number") from None
    if kind is float and not all(v == v and abs(v) != float("inf") for v in out):
        raise SweepError(f"{what}: values must be finite")
    return tuple(dict.fromkeys(out))


def parse_set(text: str) -> tuple[str, tuple]:
    """``"reference.beta=0.3,0.5"`` -> ``("reference.beta", (0.3, 0.5))`` (YAML scalars)."""
    key, sep, vals = text.partition("=")
    key = key.strip()
    if not sep or not key or not vals.strip():
        raise SweepError(f"--set: expected FIELD=VALUE[,VALUE...], got {text!r}")
    values = tuple(yaml.safe_load(v.strip()) for v in vals.split(","))
    return key, values


def set_field(data: dict, dotted: str, value) -> None:
    """Set ``data[a][b][0][c] = value`` for ``"a.b.0.c"`` (mappings are created if missing)."""
    parts = dotted.split(".")
    cur = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(cur, list):
            try:
                idx = int(part)
                if last:
                    cur[idx] = value
                else:
                    cur = cur[idx]
            except (ValueError, IndexError):
                raise SweepError(f"--set {dotted}: {part!r} is not an index of the list") from None
        elif isinstance(cur, dict):
            if last:
                cur[part] = value
            else:
                cur = cur.setdefault(part, {})
        else:
            raise SweepError(f"--set {dotted}: {'.'.join(parts[:i])} is not a mapping or list")


# ----------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class SweepSpec:
    """What to sweep.  Every axis is a tuple of values; ``(None,)`` keeps the file's value."""

    missions: tuple[str, ...]
    seed: tuple = (None,)
    delay_s: tuple = (None,)
    jitter_s: tuple = (None,)
    loss: tuple = (None,)
    burst_loss: tuple = (None,)
    duration_s: tuple = (None,)
    sets: tuple[tuple[str, tuple], ...] = ()
    burst_length: float = 4.0
    sample: int | None = None
    sample_seed: int = 0
    transport: str = "inproc"

    def swept_axes(self) -> list[str]:
        """Axes (impairments and ``set:`` fields) with more than one value."""
        names = [a for a in AXES if len(getattr(self, a)) > 1]
        return names + [f"set:{k}" for k, v in self.sets if len(v) > 1]


@dataclass
class Run:
    """One run of the plan: its grid index, parameters and key."""

    index: int
    mission: str  # as given (bundled name or path)
    params: dict  # AXES + "set:FIELD" -> value (None: the file's value)
    key: str = ""
    text: str = ""  # the mission file's text
    filename: str = ""


@dataclass
class Plan:
    spec: SweepSpec
    runs: list[Run]
    columns: list[str] = field(default_factory=list)


def _mission_text(name: str) -> tuple[str, str, str]:
    """(display name, file name, text) of a bundled name or a mission path."""
    from refswarm.missions.rundir import resolve

    path = resolve(name)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SweepError(f"mission {name!r}: cannot read {path}: {exc.strerror}") from None
    return path.stem, path.name, text


def mission_for(text: str, params: dict, burst_length: float, source: str) -> str:
    """The mission text of one run: the file itself, or a copy with ``--set``/burst edits."""
    edits = {k[4:]: v for k, v in params.items() if k.startswith("set:")}
    burst = params.get("burst_loss")
    if not edits and burst is None:
        return text
    data = yaml.safe_load(text)
    for dotted, value in edits.items():
        set_field(data, dotted, value)
    if burst is not None:
        # Gilbert-Elliott with a lossless good state and a lossy bad state: stationary loss
        # p_gb / (p_gb + p_bg) = burst, mean burst length 1 / p_bg packets.
        p_bg = 1.0 / burst_length
        p_gb = burst * p_bg / (1.0 - burst) if burst < 1 else 1.0
        data.setdefault("link", {})["loss"] = {
            "model": "gilbert" if burst > 0 else "none",
            "p_gb": min(p_gb, 1.0),
            "p_bg": p_bg,
            "loss_good": 0.0,
            "loss_bad": 1.0,
        }
    return f"# {source} with sweep edits {json.dumps(edits)}\n" + yaml.safe_dump(
        data, sort_keys=False
    )


def run_key(mission: str, params: dict, text: str, transport: str) -> str:
    """A readable, stable name of a run: mission, seed and a hash of everything that matters."""
    blob = json.dumps(
        {"p": params, "t": hashlib.sha256(text.encode()).hexdigest(), "x": transport},
        sort_keys=True,
    )
    seed = params.get("seed")
    return f"{mission}-s{'file' if seed is None else seed}-{hashlib.sha256(blob.encode()).hexdigest()[:10]}"


def make_plan(spec: SweepSpec) -> Plan:
    """Expand the grid (or draw ``spec.sample`` runs of it) and check every mission edit."""
    from refswarm.missions.loader import MissionError, parse

    if not spec.missions:
        raise SweepError("name at least one mission (a file or a bundled name)")
    if any(v is not None and not v >= 0 for a in AXES[1:] for v in getattr(spec, a)):
        raise SweepError("--delay, --jitter, --loss, --burst-loss and --duration must be >= 0")
    for a in ("loss", "burst_loss"):
        if any(v is not None and v > 1 for v in getattr(spec, a)):
            raise SweepError(f"--{a.replace('_', '-')} values must be in [0, 1]")
    if any(v is not None and v >= 1 for v in spec.burst_loss):
        raise SweepError("--burst-loss values must be below 1")
    if spec.burst_loss != (None,) and spec.loss != (None,):
        raise SweepError("--loss (Bernoulli) and --burst-loss (Gilbert-Elliott) exclude each other")
    if spec.burst_length < 1:
        raise SweepError("--burst-length is a mean number of packets, >= 1")
    if spec.transport not in ("inproc", "zenoh"):
        raise SweepError(f"unknown transport {spec.transport!r}")
    texts = {m: _mission_text(m) for m in spec.missions}
    set_names = [f"set:{k}" for k, _ in spec.sets]
    axes = [getattr(spec, a) for a in AXES] + [v for _, v in spec.sets]
    grid = [
        (m, dict(zip(list(AXES) + set_names, combo, strict=True)))
        for m in spec.missions
        for combo in itertools.product(*axes)
    ]
    if spec.sample is not None:
        import numpy as np

        if not 0 < spec.sample:
            raise SweepError("--sample must be positive")
        pick = np.random.default_rng(spec.sample_seed).permutation(len(grid))[: spec.sample]
        grid = [grid[i] for i in sorted(pick)]
    runs: list[Run] = []
    checked: set = set()
    for i, (m, params) in enumerate(grid):
        stem, filename, text = texts[m]
        run_text = mission_for(text, params, spec.burst_length, filename)
        check = tuple((k, repr(v)) for k, v in params.items() if k.startswith("set:"))
        if (m, check) not in checked:
            checked.add((m, check))
            try:
                parse(run_text, f"{filename} with {dict(check) or 'no edits'}")
            except MissionError as exc:
                raise SweepError(str(exc)) from None
        key = run_key(stem, params, run_text, spec.transport)
        runs.append(Run(i, m, params, key, run_text, filename))
    columns = (
        ["index", "key", "mission", *AXES, *set_names]
        + ["status", "exit_code", "score", "failed_criteria", "error"]
        + [f"m:{k}" for k in metric_columns()]
    )
    return Plan(spec, runs, columns)


# ----------------------------------------------------------------------------- one run
def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(float(value))
    return str(value)


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def execute(task: dict) -> dict:
    """Run one task (a plain dict, so that any process or Dask worker can take it).

    ``task``: ``key``, ``mission``, ``params``, ``text``, ``filename``, ``transport``, ``keep``
    (all / failed / none), ``plots``, and either ``run_dir`` (a shared file system: the run
    directory is written there) or ``run_dir=None`` (the kept directory comes back zipped).
    Returns ``{"row": ..., "archive": bytes | None, "wall_s": ..., "host": ...}``; a run that
    raises is returned as an ``error`` row, never raised.
    """
    from refswarm.missions.run_once import Impairments, failed_criteria, run_once

    t0 = time.perf_counter()
    params = task["params"]
    tmp = Path(tempfile.mkdtemp(prefix="refswarm-sweep-"))
    out = Path(task["run_dir"]) if task.get("run_dir") else tmp / "run"
    if out.exists():
        shutil.rmtree(out)  # a previous, interrupted attempt
    status, code, error, sc = "error", 3, "", {}
    try:
        src = tmp / task["filename"]
        src.write_text(task["text"])
        imp = Impairments(
            seed=params.get("seed"),
            delay_s=params.get("delay_s"),
            jitter_s=params.get("jitter_s"),
            loss=params.get("loss"),
            duration_s=params.get("duration_s"),
        )
        sc = run_once(src, out, imp, plot=task.get("plots", False), transport=task["transport"])
        status, code = ("passed", 0) if sc["passed"] else ("failed", 1)
    except Exception as exc:  # noqa: BLE001 - a crashed run is a result of the sweep
        import traceback

        error = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500]
        out.mkdir(parents=True, exist_ok=True)
        (out / "error.txt").write_text(traceback.format_exc())
        (out / "mission.yaml").write_text(task["text"])
    metrics = sc.get("metrics", {})
    row = {"key": task["key"], "mission": Path(task["filename"]).stem}
    for a, v in params.items():
        row[a] = v
    if row.get("seed") is None and "seed" in sc:
        row["seed"] = sc["seed"]
    row.update(
        status=status,
        exit_code=code,
        score=sc.get("score"),
        failed_criteria=";".join(n for n, _, _ in failed_criteria(sc)),
        error=error,
    )
    for k in metric_columns():
        row[f"m:{k}"] = metrics.get(k)
    keep = task["keep"] == "all" or (task["keep"] == "failed" and status != "passed")
    archive = None
    if keep and out.exists() and not task.get("run_dir"):
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(out.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(out).as_posix())
        archive = buf.getvalue()
    if not keep and out.exists():
        shutil.rmtree(out, ignore_errors=True)
    shutil.rmtree(tmp, ignore_errors=True)
    return {
        "row": {k: _cell(v) for k, v in row.items()},
        "archive": archive,
        "wall_s": metrics.get("wall_s", time.perf_counter() - t0),
        "host": socket.gethostname(),
    }


# ----------------------------------------------------------------------------- runs.csv
class RunsTable:
    """``runs.csv``: complete rows only, appended as runs finish, sorted when the sweep ends."""

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path = path
        self.columns = columns
        self.rows: dict[str, dict] = {}

    def load_finished(self, keys: set[str]) -> tuple[int, int]:
        """Read a previous ``runs.csv``; keep finished rows of this plan (errors run again).

        Returns (rows kept, rows dropped).  Rows of other plans are saved in ``runs.csv.orig``.
        """
        if not self.path.exists():
            return 0, 0
        with open(self.path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                return 0, 0
            if header != self.columns:
                raise SweepError(
                    f"{self.path} was written by a sweep with other columns; "
                    "resume with the same options or choose another --out"
                )
            rows = [dict(zip(header, r, strict=True)) for r in reader if len(r) == len(header)]
        dropped = 0
        for row in rows:
            if row["key"] in keys and row["status"] in ("passed", "failed"):
                self.rows[row["key"]] = row
            else:
                dropped += 1
        if dropped:
            shutil.copyfile(self.path, self.path.with_name(self.path.name + ".orig"))
        self.rewrite()
        return len(self.rows), dropped

    def rewrite(self) -> None:
        """Write every row, sorted by grid index, atomically."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(self.columns)
            for row in sorted(self.rows.values(), key=lambda r: int(r["index"])):
                w.writerow([row.get(c, "") for c in self.columns])
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)

    def append(self, row: dict) -> None:
        """Add one finished run: a whole line, flushed and synced before returning."""
        self.rows[row["key"]] = row
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow([row.get(c, "") for c in self.columns])
        with open(self.path, "a", newline="", encoding="utf-8") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())


def read_runs(path: Path) -> list[dict]:
    """The rows of a ``runs.csv`` as dictionaries of strings."""
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


# ----------------------------------------------------------------------------- the sweep
@dataclass
class SweepOutcome:
    out: Path
    total: int
    skipped: int
    executed: int
    counts: dict
    interrupted: bool = False


def run_sweep(
    plan: Plan,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    keep: str = "failed",
    resume: bool = False,
    plots: bool = False,
    progress: Callable[[dict, int, int], None] | None = None,
    command: str = "",
    heatmap: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
) -> SweepOutcome:
    """Execute ``plan`` into ``out`` and write the reports; see the module docstring.

    ``progress(counts, done, total)`` after every finished run.  Ctrl-C stops the workers,
    keeps the finished rows and still writes the reports of what finished.
    """
    from refswarm.missions import sweep_exec, sweep_report

    if keep not in ("all", "failed", "none"):
        raise SweepError("--keep is all, failed or none")
    sweep_report.check_options(plan, heatmap, metrics)
    out.mkdir(parents=True, exist_ok=True)
    table = RunsTable(out / "runs.csv", plan.columns)
    if (out / "runs.csv").exists() and not resume:
        raise SweepError(f"{out}/runs.csv exists: add --resume to continue it, or choose --out")
    kept_rows, _ = table.load_finished({r.key for r in plan.runs}) if resume else (0, 0)
    if not resume:
        table.rewrite()
    todo = [r for r in plan.runs if r.key not in table.rows]
    shared = scheduler is None
    tasks = [
        {
            "key": r.key,
            "index": r.index,
            "mission": r.mission,
            "params": r.params,
            "text": r.text,
            "filename": r.filename,
            "transport": plan.spec.transport,
            "keep": keep,
            "plots": plots,
            "run_dir": str((out / "runs" / r.key).resolve()) if shared else None,
        }
        for r in todo
    ]
    counts = {s: 0 for s in STATUSES}
    for row in table.rows.values():
        counts[row["status"]] += 1
    timings = out / "timings.csv"
    if not timings.exists():
        timings.write_text("key,host,wall_s\n")
    done = len(table.rows)
    total = len(plan.runs)
    if progress:
        progress(counts, done, total)

    def finished(task: dict, result: dict) -> None:
        nonlocal done
        row = dict(result["row"], index=str(task["index"]))
        if result.get("archive"):
            dest = out / "runs" / task["key"]
            shutil.rmtree(dest, ignore_errors=True)
            with zipfile.ZipFile(io.BytesIO(result["archive"])) as zf:
                zf.extractall(dest)
        table.append(row)
        with open(timings, "a", encoding="utf-8") as fh:
            fh.write(f"{task['key']},{result['host']},{float(result['wall_s']):.3f}\n")
        counts[row["status"]] += 1
        done += 1
        if progress:
            progress(counts, done, total)

    interrupted = False
    import signal
    import threading

    def _terminate(signum, frame):
        raise KeyboardInterrupt  # `kill PID` stops a sweep as Ctrl-C does

    main_thread = threading.current_thread() is threading.main_thread()
    old_term = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    try:
        if scheduler:
            sweep_exec.on_dask(scheduler, tasks, finished)
        else:
            sweep_exec.on_pool(workers or os.cpu_count() or 1, tasks, finished)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, old_term)
    table.rewrite()
    rows = list(sorted(table.rows.values(), key=lambda r: int(r["index"])))
    sweep_report.write_reports(
        out,
        rows,
        plan,
        command=command,
        heatmap=heatmap,
        metrics=metrics,
        complete=not interrupted and len(rows) == total,
    )
    return SweepOutcome(out, total, kept_rows, len(table.rows) - kept_rows, counts, interrupted)


def spec_from_args(args) -> SweepSpec:
    """A :class:`SweepSpec` from the parsed ``refswarm sweep`` options."""

    def axis(text, what, kind=float):
        return (None,) if text is None else parse_values(text, what, kind)

    return SweepSpec(
        missions=tuple(args.missions),
        seed=axis(args.seeds, "--seeds", int),
        delay_s=axis(args.delay, "--delay"),
        jitter_s=axis(args.jitter, "--jitter"),
        loss=axis(args.loss, "--loss"),
        burst_loss=axis(args.burst_loss, "--burst-loss"),
        duration_s=axis(args.duration, "--duration"),
        sets=tuple(parse_set(s) for s in (args.set or [])),
        burst_length=args.burst_length,
        sample=args.sample,
        sample_seed=args.sample_seed,
        transport=args.transport,
    )


def names(values: Iterable[str]) -> list[str]:
    """Split comma-separated option values (``--heatmap loss,delay_s``)."""
    return [v.strip() for text in values for v in text.split(",") if v.strip()]


__all__ = [
    "AXES",
    "Plan",
    "Run",
    "RunsTable",
    "SweepError",
    "SweepOutcome",
    "SweepSpec",
    "execute",
    "make_plan",
    "metric_columns",
    "parse_set",
    "parse_values",
    "read_runs",
    "run_sweep",
    "set_field",
    "spec_from_args",
]
