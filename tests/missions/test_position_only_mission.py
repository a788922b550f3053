"""The bundled target-detection-position-only mission (issue 8, part 5), first 8 s.

Vehicles that measure position only (5 mm quantum, 5 mm noise, one sample per tick) track
their references through the Chapter 7 velocity observer.  The full 45 s run passes every
criterion (``refswarm run target-detection-position-only``: tracking RMS 0.060 m against
0.034 m full-state, min separation 0.575 m); it is not repeated here for test time.
"""

from __future__ import annotations

from refswarm.missions.build import Overrides
from tests.missions.conftest import run_bundled


def test_position_only_first_seconds():
    score, _, _ = run_bundled("target-detection-position-only", Overrides(duration_s=8.0))
    c = score["criteria"]
    assert 0.046 < c["tracking_rms_m"]["value"] <= 0.18  # measured 0.092 (bounds: 0.5x-2x)
    assert c["saturation_violations"]["value"] == 0
    assert c["collisions"]["value"] == 0
    assert c["min_separation_m"]["value"] >= 0.5
    assert c["first_detection_s"]["value"] <= 8
