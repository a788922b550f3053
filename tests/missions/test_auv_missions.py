"""The AUV missions (SQUID-2 + Sec. 6.4 law).  The full runs (200 s and 120 s of 4 and 8
vehicles, ~1-2 min each) are measured with ``refswarm run``; here the first 30 s of the
target-detection mission (formation, detection and the decision to investigate)."""

from refswarm.missions.build import Overrides
from tests.missions.conftest import run_bundled


def test_auv_target_detection_first_30_s():
    sc, _, _ = run_bundled("auv-target-detection", Overrides(duration_s=30.0))
    m = sc["metrics"]
    assert m["saturation_violations"] == 0
    assert 0.0085 < m["tracking_rms_m"] <= 0.035  # measured 0.017 (bounds: 0.5x-2x)
    assert m["collisions"] == 0 and m["min_separation_m"] >= 0.5
    assert m["decisions"] >= 1 and m["replicas_bit_identical"] is True
