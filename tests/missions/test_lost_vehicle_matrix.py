"""A vehicle lost at every stage of target-detection (issue 14): the mission completes sensibly.

Bundled seed 7, lossless 0.5 s link: vehicle 3 reports the target at 3.55 s, the Master sends
3 and 2 (stamp 5.56 s), 2 reaches it at 13.12 s, 3 at 13.99 s, regroup stamped 15.50 s.
"""

from pathlib import Path

import pytest

from refswarm.missions.build import build
from refswarm.missions.loader import load
from refswarm.missions.runner import run
from refswarm.missions.schema import FailureSpec
from refswarm.missions.scoring import score

LIB = Path(__file__).resolve().parents[2] / "missions" / "library"
INVESTIGATE, REGROUP, LOST = 2, 3, 4


def _run(vehicle: int, at_s: float):
    mission, lines, source = load(LIB / "target-detection.yaml")
    mission = mission.model_copy(
        update={"duration_s": 30.0, "failures": [FailureSpec(vehicle=vehicle, at_s=at_s)]}
    )
    return score(run(build(mission, lines, source)))


@pytest.mark.parametrize(
    ("vehicle", "at_s", "stage"),
    [
        (2, 2.0, "before detection"),
        (2, 9.0, "investigating"),
        (3, 13.5, "after its partner reached the target"),
        (3, 20.0, "after regroup"),
        (1, 9.0, "the Master, investigating"),
    ],
)
def test_vehicle_lost_at_every_stage(vehicle, at_s, stage):
    sc, log = _run(vehicle, at_s)
    m = sc["metrics"]
    tasks = [(e["task"], e["stamp_s"], e["vehicles"]) for e in log["decisions"]]
    lost = [t for t in tasks if t[0] == LOST]
    assert len(lost) == 1 and lost[0][2] == [vehicle], stage
    inv = [t for t in tasks if t[0] == INVESTIGATE]
    assert len(inv) == 1, stage
    if stage == "before detection":
        assert vehicle not in inv[0][2]  # the two closest *live* vehicles are sent
        assert m["targets_identified"] == 1
    regroup = [t for t in tasks if t[0] == REGROUP]
    # the investigation always ends: also when the last missing investigator is lost
    assert len(regroup) == 1, (stage, tasks)
    if stage == "after its partner reached the target":
        assert regroup[0][1] > at_s  # issued because of the loss, not a report
    assert m["collisions"] == 0 and m["decisions_undelivered"] == 0, stage
    assert m["replicas_bit_identical"], stage
    assert m["final_max_desired_offset_m"] <= 2.5, stage  # survivors back on the survey
