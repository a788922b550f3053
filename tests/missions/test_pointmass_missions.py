"""Point-mass variants: Theorem 2.4.1 vehicles tracking their own team references."""

import pytest

from refswarm.missions.build import Overrides
from tests.missions.conftest import run_bundled

#: tracking RMS measured on the bundled runs (the bound is 2x: a change that doubles it fails)
POINTMASS_RMS = {
    "formation-delay-pointmass": 0.0089,
    "collision-one-group-pointmass": 0.0077,  # 0.018 before closing/obstacle damping
    "target-detection-pointmass": 0.017,  # 0.034 before closing/obstacle damping (issue 14)
}


@pytest.mark.parametrize("name", sorted(POINTMASS_RMS))
def test_pointmass_variant_passes(name):
    sc, _, result = run_bundled(name)
    failed = {k: c for k, c in sc["criteria"].items() if not c["passed"]}
    assert sc["passed"], failed
    m = sc["metrics"]
    assert m["saturation_violations"] == 0  # observed before the clamp (vehicle_kinds)
    assert 0.5 * POINTMASS_RMS[name] < m["tracking_rms_m"] <= 2.0 * POINTMASS_RMS[name]
    assert m["replicas_bit_identical"] is True


def _two_groups_pointmass_unlimited(duration_s: float):
    """collision-two-groups-pointmass with the dissertation's unlimited reference."""
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.rundir import LIBRARY
    from refswarm.missions.runner import run
    from refswarm.missions.scoring import score

    mission, lines, _ = load(LIBRARY / "collision-two-groups-pointmass.yaml")
    mission.reference.accel_max = None
    mission.reference.closing_damping = 0.0
    mission.reference.obstacle_damping = 0.0
    for v in mission.team.vehicles:
        v.velocity = None  # the default: the desired velocity
    result = run(build(mission, lines, "unlimited", Overrides(duration_s=duration_s)))
    return score(result)[0], result


def test_two_groups_pointmass_finding():
    """FINDING (kept as a test): with the unlimited reference the crossing groups of (b2)
    demand reference accelerations (tens of m/s^2) that an 8 N point mass cannot follow, so
    actual separations fall well below the reference separations at every crossing."""
    # the first crossing (x = 10 m, t = 10 s) already shows it; 13 s keeps the test cheap
    sc, result = _two_groups_pointmass_unlimited(13.0)
    m = sc["metrics"]
    assert not sc["passed"]
    assert m["min_separation_m"] < 0.5
    assert m["saturation_violations"] == 0 and m["replicas_bit_identical"] is True
    import numpy as np

    from refswarm.missions.scoring import canonical

    canon, _ = canonical(result)
    hist = canon._hist[: result.scenario.n_ticks + 1]
    pos = hist[:, :, :2]
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    d[:, range(8), range(8)] = np.inf
    assert d.min() >= 0.5  # the reference separation is still enforced
    acc = np.linalg.norm(np.diff(hist[:, :, 2:], axis=0), axis=-1) / 0.01
    assert acc.max() > 20.0  # what the references ask (measured 40-90 m/s^2)


def test_two_groups_pointmass_damped_reference_passes():
    """The references with closing and obstacle damping (start at rest): the bundled mission
    passes its unchanged criteria, and the references ask a few m/s^2 at the crossings, not
    the 40-90 m/s^2 of (10.7) alone."""
    sc, _, result = run_bundled("collision-two-groups-pointmass")
    failed = {k: c for k, c in sc["criteria"].items() if not c["passed"]}
    assert sc["passed"], failed
    m = sc["metrics"]
    assert m["saturation_violations"] == 0
    assert m["tracking_rms_m"] <= 0.05  # measured 0.022: the damped reference is flyable
    assert m["min_separation_m"] >= 0.8  # measured 0.95
    import numpy as np

    from refswarm.missions.scoring import canonical

    canon, _ = canonical(result)
    hist = canon._hist[: result.scenario.n_ticks + 1]
    acc = np.linalg.norm(np.diff(hist[:, :, 2:], axis=0), axis=-1) / 0.01
    assert acc.max() < 10.0  # measured 5.95 m/s^2


@pytest.mark.parametrize(("seed", "duration_s"), [(1, None), (7, 12.0)])
def test_two_groups_pointmass_passes_at_seeds_the_limited_reference_failed(seed, duration_s):
    """With accel_max 2 m/s^2 (which capped (10.8) too) seed 1 ended 2.508 m from its desired
    point and at seed 7 the crowd at the x = 10 m crossing pressed a reference to 0.30 m of
    obstacle (10, 3) at 9.9 s."""
    sc, _, _ = run_bundled(
        "collision-two-groups-pointmass", Overrides(seed=seed, duration_s=duration_s)
    )
    m = sc["metrics"]
    assert m["min_obstacle_clearance_m"] >= 0.5 and m["min_separation_m"] >= 0.5
    if duration_s is None:  # the final offset is the end of the mission's own 30 s
        failed = {k: c for k, c in sc["criteria"].items() if not c["passed"]}
        assert not failed, failed


def test_two_groups_limited_reference_finding():
    """FINDING (kept as a test): limiting the references to a point mass's acceleration
    (reference.accel_max) makes them flyable but no longer separated: the short-range force
    (10.7) (steep below about 1 m) cannot stop a 5 m/s head-on crossing with 2 m/s^2 per
    vehicle (about 3 m of braking), so the references themselves collide.  The limit alone
    does not fix collision-two-groups-pointmass; it needs an anticipatory (velocity-aware)
    avoidance term, not built here."""
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.rundir import LIBRARY
    from refswarm.missions.runner import run
    from refswarm.missions.scoring import score

    mission, lines, _ = load(LIBRARY / "collision-two-groups.yaml")
    mission.reference.accel_max = 2.0
    scn = build(mission, lines, "limited", Overrides(duration_s=12.0))
    m = score(run(scn))[0]["metrics"]
    assert m["max_reference_speed_mps"] < 5.0
    assert m["min_separation_m"] < 0.3  # ideal vehicles: actual = reference (measured 0.05)
    assert m["replicas_bit_identical"] is True


def test_quadrotor_target_detection_passes():
    sc, log, result = run_bundled("target-detection-quadrotor")
    failed = {k: c for k, c in sc["criteria"].items() if not c["passed"]}
    assert sc["passed"], failed
    m = sc["metrics"]
    assert m["saturation_violations"] == 0
    assert 0.0 < m["tracking_rms_m"] <= 0.25  # measured 0.125
    assert m["min_separation_m"] >= 0.5  # the bundled seed 7 (seed dependence: see below)
    assert m["targets_identified"] == 1 and m["replicas_bit_identical"] is True
    movers = [v.mover for v in result.scenario.vehicles]
    # the commanded p2, before the clamp: in the box up to round-off (1e-12)
    assert all(mv.p2_min >= -1e-12 and mv.p2_max_seen <= 1.0 + 1e-12 for mv in movers)
    assert all(mv.p2_rate_max <= 10.0 * (1 + 1e-9) for mv in movers)
    assert all(abs(mv.altitude_m() - 10.0) < 0.3 for mv in movers)
    canon_acc = [v.replica.plan.params.accel_max for v in result.scenario.vehicles]
    assert canon_acc == [3.0] * 4


def test_quadrotor_target_detection_start_keeps_the_separation_at_every_seed_tried():
    """Over the first 2.5 s seeds 1-4 kept 0.60, 0.47, 0.65 and 0.70 m before the references
    had closing and obstacle damping (seed 2: 0.47 m at t = 1.9 s, the vehicles lagging
    references that converged sharply); with them every one keeps 0.5 m."""
    seps = []
    for seed in (1, 2, 3, 4):
        sc, _, _ = run_bundled("target-detection-quadrotor", Overrides(seed=seed, duration_s=2.5))
        assert sc["metrics"]["saturation_violations"] == 0
        seps.append(sc["metrics"]["min_separation_m"])
    assert min(seps) >= 0.5, seps


def test_one_group_pointmass_keeps_its_separation_at_a_seed_that_collided():
    """With the dissertation's reference alone seed 7 came within 0.35 m at t = 13.2 s (13 of
    seeds 1-40 collided); with closing and obstacle damping it keeps 0.79 m."""
    sc, _, _ = run_bundled("collision-one-group-pointmass", Overrides(seed=7, duration_s=14.0))
    m = sc["metrics"]
    assert m["saturation_violations"] == 0 and m["collisions"] == 0
    assert m["min_separation_m"] >= 0.5 and m["min_obstacle_clearance_m"] >= 0.5
