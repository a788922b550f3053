"""Catch-up after an outage longer than the replica history, and partitions (issue 14)."""

from pathlib import Path

from refswarm.missions.build import build
from refswarm.missions.loader import load
from refswarm.missions.runner import run
from refswarm.missions.schema import LinkSpec, PartitionSpec
from refswarm.missions.scoring import score

LIB = Path(__file__).resolve().parents[2] / "missions" / "library"


def _formation(**update):
    mission, lines, source = load(LIB / "formation-delay.yaml")
    return mission.model_copy(update=update), lines, source


def test_vehicle_cut_off_longer_than_its_history_rebuilds_and_rejoins_bit_identical():
    # vehicle 4 hears nobody from 10 s to 30 s; the spacing order of 15 s reaches it 15 s
    # late, three times its 5 s history: it rebuilds its replica from the start
    cut = PartitionSpec(from_s=10.0, to_s=30.0, a=[1, 2, 3], b=[4])
    mission, lines, source = _formation(
        duration_s=34.0, history_s=5.0, link=LinkSpec(delay_s=0.5, partitions=[cut])
    )
    result = run(build(mission, lines, source))
    sc, log = score(result)
    m = sc["metrics"]
    v4 = next(v for v in result.scenario.vehicles if v.id == 4)
    assert v4.rebuilds >= 1 and not v4.replica.diverged
    (entry,) = log["decisions"]
    got = entry["applied"]["4"]
    assert got["status"] == "rebuilt" and got["received_s"] >= 30.0
    assert m["decisions_undelivered"] == 0
    assert m["replicas_bit_identical"] and m["replica_divergence_max_m"] == 0
    assert m["collisions"] == 0
