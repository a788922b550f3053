"""The MAVLink demo mission ``quadrotor-formation`` flies (issue 6, item 6): the first 14 s
in-process (the full 600 s run is what ``--realtime --mavlink`` shows a user)."""

from __future__ import annotations

import numpy as np

from refswarm.missions.build import Overrides
from tests.missions.conftest import run_bundled


def test_four_quadrotors_take_off_to_10_m_and_keep_apart():
    sc, _, result = run_bundled("quadrotor-formation", Overrides(duration_s=14.0))
    m = sc["metrics"]
    assert len(result.scenario.vehicles) == 4
    assert m["saturation_violations"] == 0 and m["collisions"] == 0
    assert m["min_separation_m"] >= 0.5
    final = np.array([v.mover.position() for v in result.scenario.vehicles])
    assert np.all(np.abs(final[:, 2] - 10.0) < 0.3), final  # up 10 m (team z is Up)
    start = np.array([v.position for v in result.scenario.mission.team.vehicles])
    assert np.all(start[:, 2] == 0.0)  # from the ground
    # and the formation drifts north-east at the trajectory's 0.2 m/s (0.1414 m/s on each
    # axis): the mean velocity measured 0.1411, 3.2e-4 off; the bound is about 2x that
    vel = np.array([v.mover.velocity() for v in result.scenario.vehicles])
    assert np.allclose(vel[:, :2].mean(axis=0), 0.2 / np.sqrt(2.0), rtol=0, atol=7e-4), vel
