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


def test_target_detection_pointmass_keeps_its_separation_while_the_pair_closes():
    """Old mission (pair spacing lowered over 2 s, inside the cloud): 0.39 m at t = 8.3 s."""
    sc, _, _ = run_bundled("target-detection-pointmass", Overrides(seed=3, duration_s=11.0))
    m = sc["metrics"]
    assert m["saturation_violations"] == 0
    assert m["collisions"] == 0
    assert m["min_separation_m"] >= 0.5, m["min_separation_t_s"]


@pytest.mark.parametrize("seed", [5, 8])
def test_target_detection_pointmass_start_keeps_its_separation(seed):
    """Old mission (the dissertation's reference only): 0.35 m at t = 2.0 s (seed 5) and
    0.16 m at 1.6 s (seed 8: references 1.45 m apart, vehicles lagging 0.5 and 0.9 m behind
    references kicked at 26 m/s^2); closing damping lets the references part gently."""
    sc, _, _ = run_bundled("target-detection-pointmass", Overrides(seed=seed, duration_s=2.5))
    m = sc["metrics"]
    assert m["saturation_violations"] == 0
    assert m["collisions"] == 0
    assert m["min_separation_m"] >= 0.5, m["min_separation_t_s"]


def test_target_detection_pointmass_vehicle_keeps_clear_of_the_obstacle_its_reference_grazes():
    """Old mission, seed 9: a reference turned at 16 m/s^2 by obstacle (7, -17) and its
    vehicle, 0.6 m behind, passed 0.34 m from it; obstacle damping starts the turn at 3 m."""
    sc, _, _ = run_bundled("target-detection-pointmass", Overrides(seed=9, duration_s=9.0))
    m = sc["metrics"]
    assert m["saturation_violations"] == 0
    assert m["min_obstacle_clearance_m"] >= 0.5
    assert m["min_separation_m"] >= 0.5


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


def test_target_detection_position_only_start_keeps_its_separation():
    """Old mission (the dissertation's reference only), seed 8: 0.21 m at t = 1.9 s."""
    sc, _, _ = run_bundled("target-detection-position-only", Overrides(seed=8, duration_s=2.5))
    m = sc["metrics"]
    assert m["saturation_violations"] == 0
    assert m["collisions"] == 0
    assert m["min_separation_m"] >= 0.5, m["min_separation_t_s"]
