"""Mission files as pytest tests (registered as the ``refswarm`` ``pytest11`` plugin).

``pytest --missions DIR`` collects every ``*.yaml`` mission in DIR (and below), and any pytest
run collects files named ``*.mission.yaml``.  Each mission becomes one test item per seed that
runs it in-process and passes when its criteria hold; a failure lists the failing criteria with
their values and limits, and the run directory.  Seeds: ``--mission-seeds 1-10``, else a
``seeds:`` list in the file (``seeds: [1, 2, 3]`` or ``seeds: 1-10``), else the file's ``seed``.
Works with pytest-xdist (``-n 2``): items are independent and write separate run directories.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import pytest

SUFFIXES = (".mission.yaml", ".mission.yml")


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("refswarm", "refswarm missions as tests")
    group.addoption(
        "--missions",
        action="append",
        default=[],
        metavar="DIR",
        help="collect every mission file (*.yaml) in DIR as a test (repeatable)",
    )
    group.addoption(
        "--mission-seeds",
        metavar="SEEDS",
        help="one test per seed, e.g. 1-10 or 1,4,9 (instead of each file's seeds)",
    )
    group.addoption(
        "--mission-out",
        metavar="DIR",
        help="where the run directories go (default runs/pytest/ under the rootdir)",
    )


def pytest_configure(config: pytest.Config) -> None:
    dirs = [str(Path(d)) for d in config.getoption("missions")]
    if not dirs:
        return
    for d in dirs:
        if not Path(d).is_dir():
            raise pytest.UsageError(f"--missions {d}: not a directory")
    if config.args_source != pytest.Config.ArgsSource.ARGS:
        config.args[:] = dirs  # `pytest --missions DIR`: exactly the missions
    else:
        config.args.extend(d for d in dirs if d not in config.args)


def _mission_dirs(config: pytest.Config) -> list[Path]:
    return [Path(d).resolve() for d in config.getoption("missions")]


def pytest_collect_file(file_path: Path, parent: pytest.Collector):
    name = file_path.name
    if name.endswith(SUFFIXES):
        return MissionFile.from_parent(parent, path=file_path)
    if file_path.suffix in (".yaml", ".yml"):
        resolved = file_path.resolve()
        if any(resolved.is_relative_to(d) for d in _mission_dirs(parent.config)):
            return MissionFile.from_parent(parent, path=file_path)
    return None


def parse_seeds(value, what: str) -> list[int]:
    """``[1, 2]``, ``3``, ``"1-10"`` or ``"1,4,9"`` -> a list of seeds."""
    if isinstance(value, int) and not isinstance(value, bool):
        return [value]
    if isinstance(value, list) and value and all(isinstance(v, int) for v in value):
        return list(dict.fromkeys(value))
    if isinstance(value, str):
        out: list[int] = []
        for part in value.split(","):
            m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
            if not m:
                break
            lo = int(m.group(1))
            out.extend(range(lo, int(m.group(2) or lo) + 1))
        else:
            if out:
                return list(dict.fromkeys(out))
    raise ValueError(f"{what}: expected seeds such as [1, 2, 3] or 1-10, got {value!r}")


def split_seeds(text: str) -> tuple[str, object, int | None]:
    """The mission text without its top-level ``seeds:`` key (those lines become comments, so
    every other line keeps its number), the raw ``seeds`` value and its line."""
    import yaml

    lines = text.splitlines(keepends=True)
    start = next((i for i, ln in enumerate(lines) if re.match(r"seeds\s*:", ln)), None)
    if start is None:
        return text, None, None
    end = start + 1
    while end < len(lines) and (lines[end][:1] in (" ", "\t", "-") or not lines[end].strip()):
        end += 1
    value = yaml.safe_load("".join(lines[start:end])).get("seeds")
    for i in range(start, end):
        lines[i] = "# " + lines[i]
    return "".join(lines), value, start + 1


class MissionFile(pytest.File):
    """One mission file: one :class:`MissionItem` per seed."""

    def collect(self):
        text = self.path.read_text()
        stripped, raw, line = split_seeds(text)
        opt = self.config.getoption("mission_seeds")
        try:
            if opt:
                seeds: list[int | None] = parse_seeds(opt, "--mission-seeds")
            elif raw is not None:
                seeds = parse_seeds(raw, f"{self.path}:{line}: field seeds")
            else:
                seeds = [None]
        except ValueError as exc:
            raise self.CollectError(str(exc)) from None
        import yaml

        try:
            data = yaml.safe_load(stripped)
            name = data.get("name", self.path.stem) if isinstance(data, dict) else self.path.stem
        except yaml.YAMLError:
            name = self.path.stem  # the item reports the syntax error with its line
        for seed in seeds:
            label = name if seed is None else f"{name}[seed={seed}]"
            yield MissionItem.from_parent(
                self, name=label, mission=name, seed=seed, text=stripped if raw else None
            )


class MissionFailed(Exception):
    """The run finished but did not meet its criteria."""

    def __init__(self, score: dict, run_dir: Path) -> None:
        super().__init__(score.get("mission"))
        self.score = score
        self.run_dir = run_dir


class MissionBroken(Exception):
    """The mission file cannot be run (the message names file, line and field)."""


class MissionItem(pytest.Item):
    def __init__(self, *, mission: str, seed: int | None, text: str | None, **kw) -> None:
        super().__init__(**kw)
        self.mission = mission
        self.seed = seed
        self.text = text  # the file without its seeds: key, or None to run the file itself
        self.run_dir: Path | None = None

    def _out(self) -> Path:
        base = self.config.getoption("mission_out")
        root = Path(base) if base else self.config.rootpath / "runs" / "pytest"
        tag = "file-seed" if self.seed is None else f"s{self.seed}"
        return root / f"{self.mission}-{tag}"

    def runtest(self) -> None:
        from refswarm.missions.loader import MissionError
        from refswarm.missions.run_once import Impairments, run_once

        self.run_dir = self._out()
        with tempfile.TemporaryDirectory(prefix="refswarm-mission-") as tmp:
            src = self.path
            if self.text is not None:
                src = Path(tmp) / self.path.name
                src.write_text(self.text)
            try:
                sc = run_once(src, self.run_dir, Impairments(seed=self.seed))
            except MissionError as exc:
                raise MissionBroken(str(exc).replace(str(src), str(self.path))) from None
        self.user_properties.append(("run_dir", str(self.run_dir)))
        self.user_properties.append(("score", sc.get("score")))
        if not sc["passed"]:
            raise MissionFailed(sc, self.run_dir)

    def repr_failure(self, excinfo, style=None):
        exc = excinfo.value
        if isinstance(exc, MissionBroken):
            return f"bad mission file: {exc}"
        if isinstance(exc, MissionFailed):
            from refswarm.missions.run_once import failed_criteria

            sc = exc.score
            out = [
                f"mission {sc.get('mission')} (seed {sc.get('seed')}) failed its criteria, "
                f"score {sc.get('score', 0):.0f}:"
            ]
            for name, value, limit in failed_criteria(sc):
                out.append(f"  {name} = {value!r}  (limit {limit})")
            out.append(f"run directory: {exc.run_dir}")
            return "\n".join(out)
        return super().repr_failure(excinfo, style=style)

    def reportinfo(self):
        seed = "file seed" if self.seed is None else f"seed {self.seed}"
        return self.path, None, f"mission {self.mission} ({seed})"
