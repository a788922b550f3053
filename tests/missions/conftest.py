"""Shared, cached mission runs (each bundled mission is run once per test session)."""

from functools import cache

from refswarm.missions.build import Overrides, build
from refswarm.missions.loader import load
from refswarm.missions.rundir import LIBRARY
from refswarm.missions.runner import run
from refswarm.missions.scoring import score

NO_OVERRIDES = Overrides()


@cache
def run_bundled(name: str, ov: Overrides = NO_OVERRIDES):
    """(score dict, decision log, RunResult) of a bundled mission."""
    path = LIBRARY / f"{name}.yaml"
    mission, lines, _ = load(path)
    scn = build(mission, lines, str(path), ov)
    result = run(scn)
    sc, log = score(result)
    return sc, log, result
