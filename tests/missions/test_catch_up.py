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


def test_partition_heals_into_one_order_centralized_and_decentralized():
    # {1, 2} and {3, 4} cannot hear each other from 2 s to 16 s (both sides detect the target)
    mission, lines, source = load(LIB / "target-detection.yaml")
    cut = PartitionSpec(from_s=2.0, to_s=16.0, a=[1, 2], b=[3, 4])
    for mode in ("centralized", "decentralized"):
        dm = mission.decision_making.model_copy(update={"mode": mode})
        link = mission.link.model_copy(update={"partitions": [cut]})
        m2 = mission.model_copy(update={"duration_s": 30.0, "decision_making": dm, "link": link})
        sc, log = score(run(build(m2, lines, source)))
        m = sc["metrics"]
        assert m["decisions_undelivered"] == 0, mode
        assert m["replicas_bit_identical"] and m["replica_divergence_max_m"] == 0, mode
        inv = [e for e in log["decisions"] if e["task"] == 2]
        if mode == "decentralized":
            # each side sent its own pair to the same target; in the merged order the first
            # (stamp, issuer, seq) wins and the other is ignored by the guard everywhere
            assert len({e["issuer"] for e in inv}) == 2, inv
        # (safety is not asserted: an order replayed 14 s late can bring vehicles close,
        # docs/reliable-delivery.md "Partitions")


def test_the_catch_up_works_over_zenoh_as_in_process(tmp_path):
    """The same outage, each vehicle its own process over Zenoh: vehicle 4 asks a teammate
    for the log over the team channel (a ``log_request`` report; the answer is the decision
    log's messages again), rebuilds from the start and ends with the in-process run's
    results, bit for bit (the wall-clock metrics aside)."""
    from refswarm.missions.launcher import LaunchOptions, run_processes
    from refswarm.missions.loader import dump_yaml
    from tests.missions.zenoh_helpers import strip, vehicle_processes

    cut = PartitionSpec(from_s=10.0, to_s=30.0, a=[1, 2, 3], b=[4])
    mission, lines, source = _formation(
        duration_s=34.0, history_s=5.0, link=LinkSpec(delay_s=0.5, partitions=[cut])
    )
    path = tmp_path / "catch-up.yaml"
    path.write_text(dump_yaml(mission.model_dump(mode="json", by_alias=True, exclude_none=True)))
    res, fig = run_processes(path, None, LaunchOptions(log_dir=tmp_path / "logs"))
    assert vehicle_processes(fig["run_id"]) == []
    sc, log = score(res)
    (entry,) = log["decisions"]
    assert entry["applied"]["4"]["status"] == "rebuilt"
    m, ref = sc["metrics"], score(run(build(*load(path))))[0]["metrics"]
    assert m["decisions_undelivered"] == 0 and m["replicas_bit_identical"]
    assert strip(sc) == strip({"metrics": ref})
