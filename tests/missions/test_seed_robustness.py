"""Bundled missions at seeds other than their own (issue 14, item 7).

The seed draws the initial positions (team.initial) and the vehicles' true mass, drag and
inertia errors.  The full pass-rate table over seeds 1-40 is a benchmark
(benchmarks/seed_robustness.py); these tests pin the seeds and the moments at which the old
missions lost their separation, over the first seconds only (test time).
"""

from __future__ import annotations

import pytest
from refswarm.missions.build import Overrides

from tests.missions.conftest import run_bundled


@pytest.mark.parametrize(
    "seed, duration_s",
    [
        (
            3,
            11.0,
        ),  # old mission: 0.39 m at t = 8.3 s (the investigators' pair closing in the cloud)
        (5, 4.0),  # old mission: the start from the 3 m spread (tracking error 0.5 m at 2 s)
    ],
)
def test_target_detection_pointmass_keeps_its_separation(seed, duration_s):
    sc, _, _ = run_bundled(
        "target-detection-pointmass", Overrides(seed=seed, duration_s=duration_s)
    )
    m = sc["metrics"]
    assert m["saturation_violations"] == 0
    assert m["collisions"] == 0
    assert m["min_separation_m"] >= 0.5, m["min_separation_t_s"]


@pytest.mark.parametrize("seed", [1, 3, 5])
def test_target_detection_quadrotor_keeps_its_separation(seed):
    """Old mission: seeds 1, 3, 5 came within 0.46 m (t = 1.5 s), 0.41 m (7.7 s) and 0.20 m
    (1.9 s); of seeds 1-40 only 9 kept 0.5 m over the whole run."""
    sc, _, _ = run_bundled("target-detection-quadrotor", Overrides(seed=seed, duration_s=9.0))
    m = sc["metrics"]
    assert m["saturation_violations"] == 0
    assert m["collisions"] == 0
    assert m["min_separation_m"] >= 0.5, m["min_separation_t_s"]
    assert m["min_obstacle_clearance_m"] >= 0.5
