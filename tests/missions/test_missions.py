"""Every bundled mission (ideal vehicles) against its criteria and the spec's §5 claims."""

import json

import numpy as np
import pytest

from refswarm.comms.messages import Codec, Decision
from refswarm.missions.build import Overrides
from refswarm.missions.scoring import METRIC_KEYS, WALL_CLOCK_KEYS
from tests.missions.conftest import run_bundled

IDEAL = [
    "formation-delay",
    "collision-one-group",
    "collision-two-groups",
    "target-detection",
    "survey-long",
]


def _assert_replicas_identical(result):
    """Compare the full stored replica states of all live vehicles, element by element."""
    live = [v for v in result.scenario.vehicles if not v.lost]
    ref = live[0].replica
    k0 = max(0, ref.k - ref.H)
    first = ref.history(k0, ref.k)
    for v in live[1:]:
        assert v.replica.k == ref.k
        assert np.array_equal(v.replica.history(k0, ref.k), first), f"vehicle {v.id} differs"
        assert [d.key for d in v.replica.log] == [d.key for d in ref.log]


@pytest.mark.parametrize("name", IDEAL)
def test_bundled_mission_passes_its_criteria(name):
    sc, _, result = run_bundled(name)
    failed = {k: c for k, c in sc["criteria"].items() if not c["passed"]}
    assert sc["passed"], failed
    assert set(METRIC_KEYS) <= set(sc["metrics"])
    _assert_replicas_identical(result)
    m = sc["metrics"]
    assert m["min_separation_m"] >= 0.5 and m["collisions"] == 0
    assert m["decisions_undelivered"] == 0 and m["replica_divergence_max_m"] == 0.0
    saving = m["baseline_broadcast_bytes"] / max(m["comm_bytes"], 1)
    assert saving >= (1000 if name == "survey-long" else 100)


def test_formation_delay_transient_is_about_the_delay():
    """Spec §3.1: 5 s delay; D_trk > 0.1 m for <= delay + 2.5 s, ending <= t2 + 2.5 s."""
    m = run_bundled("formation-delay")[0]["metrics"]
    assert m["replica_divergence_transient_max_m"] > 0.5  # the delay mattered (0.87 m)
    assert 4.0 <= m["tracking_transient_s"] <= 7.5
    assert m["tracking_transient_end_s"] <= 20.0 + 2.5
    assert m["decision_latency_max_s"] == pytest.approx(5.0)
    assert 1.8 <= m["final_min_separation_m"] <= 2.2  # spacing increased to about 2 m
    assert m["comm_messages"] <= 16  # 1 decision + repairs + acks, no positions


def test_collision_missions_send_nothing():
    for name in ("collision-one-group", "collision-two-groups"):
        m = run_bundled(name)[0]["metrics"]
        assert m["comm_messages"] == 0 and m["comm_bytes"] == 0
        assert m["min_obstacle_clearance_m"] >= 0.5


def test_target_detection_identifies_and_regroups():
    sc, log, result = run_bundled("target-detection")
    m = sc["metrics"]
    assert m["targets_identified"] == 1
    assert m["first_detection_s"] <= 8.0
    decs = log["decisions"]
    assert [d["task"] for d in decs] == [2, 3]
    inv = decs[0]["vehicles"]
    assert len(inv) == 2
    # the two sent are the two whose canonical references were closest at the stamp
    from refswarm.missions.scoring import canonical

    canon, _ = canonical(result)
    X = canon.state_at(decs[0]["stamp_tick"])[:, :2]
    d = np.linalg.norm(X - np.array(decs[0]["point"]), axis=1)
    ids = result.scenario.plan.ids
    assert sorted(inv) == sorted(ids[i] for i in np.argsort(d)[:2])
    tmin = result.monitor.target_min[0]
    for v in inv:
        assert tmin[result.scenario.plan.index[v]] <= 0.5
    assert m["final_max_desired_offset_m"] <= 2.5  # regrouped


def test_survey_long_loses_a_vehicle_and_keeps_agreeing():
    m = run_bundled("survey-long")[0]["metrics"]
    assert m["vehicles_lost"] == 1 and m["decisions"] == 3
    assert m["bandwidth_saving"] >= 1000
    # "keeps agreeing": every decision reached every live vehicle, the replicas stayed equal
    assert m["decisions_undelivered"] == 0
    assert m["replica_divergence_max_m"] == 0.0 and m["replicas_bit_identical"] is True


def test_same_seed_gives_the_same_score():
    a = run_bundled("formation-delay")[0]
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.rundir import LIBRARY
    from refswarm.missions.runner import run
    from refswarm.missions.scoring import score

    path = LIBRARY / "formation-delay.yaml"
    mission, lines, _ = load(path)
    b = score(run(build(mission, lines, str(path))))[0]

    def strip(s):
        s = json.loads(json.dumps(s))
        for k in WALL_CLOCK_KEYS:
            s["metrics"].pop(k)
        return s

    assert strip(a) == strip(b)


def test_heavy_loss_and_delay_still_deliver_every_decision():
    # With lead_s: auto the regroup is stamped at 43.9 s, 1.1 s before the mission's end
    # (45 s): at 40 % loss each way and 2 s delay, a repair round trip takes 4 s or more, so
    # eventual delivery is checked over 10 more seconds (at 45 s, vehicle 3 still lacks it).
    ov = Overrides(delay_s=2.0, loss=0.4, duration_s=55.0)
    sc, log, result = run_bundled("target-detection", ov)
    m = sc["metrics"]
    assert m["decisions"] == 2 and m["decisions_undelivered"] == 0
    assert m["repair_give_ups"] == 0 and m["retransmissions"] > 0
    assert m["replicas_bit_identical"] is True
    _assert_replicas_identical(result)
    for d in log["decisions"]:
        assert len(d["applied"]) == 4
    assert m["baseline_broadcast_bytes"] / m["comm_bytes"] >= 20  # repair costs, and is counted


def test_forged_and_malformed_decisions_are_rejected_and_counted():
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.rundir import LIBRARY
    from refswarm.missions.runner import run
    from refswarm.missions.scoring import score

    path = LIBRARY / "formation-delay.yaml"
    mission, lines, _ = load(path)
    scn = build(mission, lines, str(path), Overrides(duration_s=25.0))
    outsider = Codec(b"not the team key".ljust(32, b"."), scn.codec.run)
    forged = outsider.encode(Decision(1, 99, 2, 300))  # claims to be the Master
    good = scn.codec.encode(Decision(1, 98, 2, 300))
    replay_tampered = bytearray(good)
    replay_tampered[-1] ^= 0xFF
    scn.transport.inject(forged, 400)
    scn.transport.inject(bytes(replay_tampered), 401)
    scn.transport.inject(b"D\x00\x01", 402)
    result = run(scn)
    m = score(result)[0]["metrics"]
    assert m["rejected_forged"] == 2 * 4 and m["rejected_malformed"] == 4
    assert m["decisions"] == 1  # only the Master's real order
    for v in scn.vehicles:
        assert all(d.seq != 99 and d.seq != 98 for d in v.replica.log)
    _assert_replicas_identical(result)


def test_compact_cloud_before_the_decision():
    """Spec §5: centroid offset <= 0.05 m and min separation in [0.85, 1.05] m on [10, 15] s."""
    _, _, result = run_bundled("formation-delay")
    rec = result.recorder
    t = np.array(rec.ticks) * result.scenario.plan.dt
    sel = np.flatnonzero((t >= 10.0) & (t <= 15.0))
    for s in sel:
        pos = rec.actual[s][:, :2]
        des = rec.desired[s]
        assert np.linalg.norm(pos.mean(axis=0) - des.mean(axis=0)) <= 0.05
        d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)[np.triu_indices(4, 1)]
        assert 0.85 <= d.min() <= 1.05


def test_team_regroups_within_12_s_of_the_regroup_stamp():
    """Spec §5: all vehicles within 2 m of the team desired point <= 12 s after Regroup."""
    _, log, result = run_bundled("target-detection")
    regroup = [d for d in log["decisions"] if d["task"] == 3][0]
    inv = set(regroup["vehicles"])
    scn = result.scenario
    others = [scn.plan.index[v] for v in scn.plan.ids if v not in inv]
    rec = result.recorder
    t = np.array(rec.ticks) * scn.plan.dt
    done = None
    for s in np.flatnonzero(t >= regroup["stamp_s"]):
        team_point = rec.desired[s][others[0]]
        dist = np.linalg.norm(rec.actual[s][:, :2] - team_point, axis=1)
        if np.all(dist <= 2.0):
            done = t[s]
            break
    assert done is not None and done - regroup["stamp_s"] <= 12.0
