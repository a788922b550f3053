"""refswarm's public Python API: load a mission, run it, look at the result.

The ``refswarm`` command line is a thin layer over these functions (``refswarm run`` is
:func:`run_mission` with ``out=`` and ``progress=True``; ``refswarm reproduce`` is
:func:`reproduce`).
"""

from __future__ import annotations

import difflib
import math
import os
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from refswarm.missions.build import Overrides
from refswarm.missions.loader import MissionError, load, parse
from refswarm.missions.schema import Mission

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from refswarm.missions.launcher import LaunchOptions
    from refswarm.missions.runner import RunResult as _Run


def load_mission(mission: str | os.PathLike[str] | Mapping[str, Any] | Mission) -> Mission:
    """Load and validate a mission.

    Parameters
    ----------
    mission
        A path to a mission file (YAML), the name of a bundled mission (``"target-detection"``,
        see :func:`list_missions`), a mapping with the same fields as a mission file, or an
        already loaded :class:`Mission` (returned as is).

    Returns
    -------
    Mission
        The validated pydantic model (``refswarm schema`` prints its JSON Schema).

    Raises
    ------
    MissionError
        When the mission cannot be used; the message names the file, line and field
        (``target-detection.yaml:12: field team.vehicles[0].kind: ...``), the same text the
        command line prints.
    """
    if isinstance(mission, Mission):
        return mission
    if isinstance(mission, Mapping):
        import yaml

        from refswarm.missions.loader import dump_yaml

        try:
            text = dump_yaml(dict(mission))
        except yaml.YAMLError as exc:
            raise MissionError(f"<dict>:1: a value YAML cannot write: {exc}") from None
        return parse(text, "<dict>")[0]
    from refswarm.missions.rundir import resolve

    return load(resolve(os.fspath(mission)))[0]


def list_missions() -> list[str]:
    """The names of the bundled missions (``refswarm list``)."""
    from refswarm.missions.rundir import bundled

    return [p.stem for p in bundled()]


@dataclass
class RunResult:
    """What a run gives: its score, decisions, telemetry and figure.

    Attributes
    ----------
    score : dict
        The ``score.json`` contents: ``passed``, ``score`` (0-100), ``criteria`` and
        ``metrics`` (DESIGN.md lists them).
    decisions : list of dict
        The ``decisions.json`` entries: each global decision with its stamp, issuer and the
        receive/apply time on every vehicle.
    mission : Mission
        The mission that ran (before the overrides).
    out : Path or None
        The run directory, once written (``out=`` of :func:`run_mission`, or :meth:`save`).
    """

    score: dict
    decisions: list[dict]
    mission: Mission
    overrides: Overrides
    out: Path | None = None
    _run: _Run | None = field(default=None, repr=False)
    _telemetry: dict[str, np.ndarray] | None = field(default=None, repr=False)

    @property
    def passed(self) -> bool:
        """Whether every pass criterion of the mission held."""
        return bool(self.score.get("passed"))

    @property
    def metrics(self) -> dict:
        """``score["metrics"]``."""
        return self.score.get("metrics", {})

    @property
    def telemetry(self) -> dict[str, np.ndarray]:
        """The recorder's samples as arrays, one row per vehicle per sample.

        Keys: ``t`` (s), ``vehicle`` (id), ``position``, ``velocity`` (actual state),
        ``reference`` (the vehicle's own reference, which it tracks), ``desired`` (desired
        position), ``control`` (each ``(rows, dim)``, NED axes) and ``alive``.  The same rows
        as ``telemetry.csv``.  :meth:`vehicle` selects one vehicle's rows.
        """
        if self._telemetry is None:
            from refswarm.missions.telemetry import telemetry_arrays

            if self._run is None:
                raise RuntimeError(f"the run stopped with no telemetry: {self.score['failure']}")
            self._telemetry = telemetry_arrays(self._run)
        return self._telemetry

    def vehicle(self, vid: int) -> dict[str, np.ndarray]:
        """The :attr:`telemetry` rows of vehicle ``vid`` (time-ordered)."""
        tel = self.telemetry
        rows = tel["vehicle"] == vid
        if not rows.any():
            raise KeyError(f"no vehicle {vid} in this run (ids: {sorted(set(tel['vehicle']))})")
        return {k: v[rows] for k, v in tel.items()}

    def figure(self) -> Figure:
        """The run's plot (Figures 10.3-10.6 style) as a matplotlib Figure, not saved."""
        from refswarm.missions.plots import run_figure

        if self._run is None:
            raise RuntimeError(f"the run stopped with no telemetry: {self.score['failure']}")
        return run_figure(self._run, self.decisions)

    def save(self, directory: str | os.PathLike[str], *, plot: bool = True) -> Path:
        """Write the run directory (``score.json``, ``telemetry.csv``, ``decisions.json``,
        ``figure.png`` unless ``plot=False``, ``mission.yaml``, ``overrides.json``)."""
        from refswarm.missions.rundir import origin_of, prepare_output, save_run

        out = prepare_output(Path(directory))
        text = origin_of(self.mission).text
        log = {"decisions": self.decisions}
        save_run(out, self.score, log, text, self.overrides, self._run, plot)
        self.out = out
        return out

    def __repr__(self) -> str:
        m = self.metrics
        return (
            f"RunResult({self.score.get('mission')!r}, seed={self.score.get('seed')}, "
            f"passed={self.passed}, score={self.score.get('score')}, "
            f"decisions={m.get('decisions')}, comm_bytes={m.get('comm_bytes')})"
        )


def _check_overrides(seed, delay, jitter, loss, duration) -> Overrides:
    def nonneg(name: str, val, positive: bool = False) -> float | None:
        if val is None:
            return None
        val = float(val)
        if not math.isfinite(val) or val < 0 or (positive and val == 0):
            kind = "positive" if positive else "non-negative"
            raise ValueError(f"{name} must be a finite, {kind} number of seconds, not {val!r}")
        return val

    if seed is not None and (not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ValueError(f"seed must be a non-negative integer, not {seed!r}")
    if loss is not None and isinstance(loss, (int, float)) and not 0.0 <= loss <= 1.0:
        raise ValueError(f"loss must be a probability in [0, 1], not {loss!r}")
    return Overrides(
        seed=None if seed is None else int(seed),
        delay_s=nonneg("delay", delay),
        jitter_s=nonneg("jitter", jitter),
        loss=loss,
        duration_s=nonneg("duration", duration, positive=True),
    )


def run_mission(
    mission: str | os.PathLike[str] | Mapping[str, Any] | Mission,
    *,
    seed: int | None = None,
    delay: float | None = None,
    jitter: float | None = None,
    loss: float | str | None = None,
    duration: float | None = None,
    transport: str = "inproc",
    out: str | os.PathLike[str] | None = None,
    progress: bool | Callable[[dict], None] = False,
    launch: LaunchOptions | None = None,
) -> RunResult:
    """Run a mission in lockstep and score it.

    Parameters
    ----------
    mission
        Anything :func:`load_mission` takes (a path, a bundled name, a mapping, a Mission).
    seed, delay, jitter, loss, duration
        Overrides of the mission file (``--seed``, ``--delay`` s, ``--jitter`` s, ``--loss``,
        ``--duration`` s), applied to every link.  ``loss`` is a probability or the text
        ``refswarm run --loss`` takes (``"ge:0.05,0.9,2s,10s"``: Gilbert-Elliott bursts in
        simulated time; ``"gm:P_GB,P_BG,GOOD,BAD"``: per message).
    transport
        ``"inproc"`` (every vehicle in this process: fastest) or ``"zenoh"`` (one process per
        vehicle over an embedded Zenoh router, as ``refswarm run``); both give the same score
        for the same seed.
    out
        A directory to write the run into (as ``refswarm run --out``); ``None`` writes
        nothing (call :meth:`RunResult.save` later).
    progress
        ``True`` for a progress bar on the terminal, or a callable receiving a dict with
        ``t``, ``duration`` (simulated s), ``wall`` (s), ``fraction`` and ``messages``.
    launch
        Options of the vehicle processes (``transport="zenoh"`` only: a router to connect to,
        real time, vehicles started elsewhere); see
        :class:`refswarm.missions.launcher.LaunchOptions`.

    Returns
    -------
    RunResult

    Raises
    ------
    MissionError
        A mission that cannot be used (file, line and field in the message).
        (:class:`refswarm.missions.build.OverrideError`, a MissionError, for an override that
        does not fit the mission, for example a ``duration`` shorter than one step).
    ValueError
        An override out of range, an unknown transport, or an ``out`` that cannot be written
        (checked before the simulation starts).
    """
    from refswarm.missions.progress import progress_bar
    from refswarm.missions.rundir import prepare_output, simulate

    if transport not in ("inproc", "zenoh"):
        raise ValueError(f"transport must be 'inproc' or 'zenoh', not {transport!r}")
    ov = _check_overrides(seed, delay, jitter, loss, duration)
    m = load_mission(mission)
    out_dir = None if out is None else prepare_output(Path(out))
    with tempfile.TemporaryDirectory(prefix="refswarm-") as tmp:
        work = out_dir if out_dir is not None else Path(tmp)
        if progress is True:
            with progress_bar(m.name) as bar:
                sc, log, run = simulate(m, ov, bar, transport, launch, work_dir=work)
        else:
            hook = progress if callable(progress) else None
            sc, log, run = simulate(m, ov, hook, transport, launch, work_dir=work)
    res = RunResult(score=sc, decisions=log["decisions"], mission=m, overrides=ov, _run=run)
    if out_dir is not None:
        res.save(out_dir)
    return res


def list_reproductions() -> list[str]:
    """The names :func:`reproduce` knows (``refswarm reproduce --list``), in chapter order."""
    from refswarm.missions.reproduce.registry import examples

    return list(examples())


def reproduce(name: str, out: str | os.PathLike[str] | None = None) -> dict:
    """Reproduce one of the dissertation's examples and return its metrics.

    Parameters
    ----------
    name
        One of :func:`list_reproductions` (for example ``"ch2-lienard-tracking"``).
    out
        Where to write ``figure.png``, ``trajectory.csv`` and ``metrics.json``; ``None``
        writes them to a temporary directory that is removed afterwards.

    Raises
    ------
    ValueError
        An unknown name (the message suggests the closest ones).
    """
    from refswarm.missions.reproduce.registry import reproduce as _reproduce

    names = list_reproductions()
    if name not in names:
        close = difflib.get_close_matches(name, names, n=3, cutoff=0.4)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ValueError(f"unknown reproduction {name!r}{hint} (refswarm reproduce --list)")
    if out is not None:
        return _reproduce(name, Path(out))
    with tempfile.TemporaryDirectory(prefix="refswarm-") as tmp:
        return _reproduce(name, Path(tmp))


__all__ = [
    "Mission",
    "MissionError",
    "RunResult",
    "list_missions",
    "list_reproductions",
    "load_mission",
    "reproduce",
    "run_mission",
]
