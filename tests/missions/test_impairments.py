"""Missions under loss and delay: measured lead, cheap repair, bursts in time (issue 14).

Lockstep, in process, seeded; seeds the bundled missions do not use.
"""

from pathlib import Path

import pytest

from refswarm.missions.build import Overrides, build
from refswarm.missions.loader import load
from refswarm.missions.runner import run
from refswarm.missions.scoring import score

LIB = Path(__file__).resolve().parents[2] / "missions" / "library"


def _run(name: str, per: str | None = None, **ov):
    mission, lines, source = load(LIB / f"{name}.yaml")
    if per is not None:
        dm = mission.decision_making.model_copy(update={"lead_miss_per": per})
        mission = mission.model_copy(update={"decision_making": dm})
    return score(run(build(mission, lines, source, Overrides(**ov))))


@pytest.fixture(scope="module")
def lossy_long_delay():
    return _run("target-detection", seed=101, delay_s=2.0, loss="0.4")


def test_auto_lead_applies_every_decision_on_time_under_2s_delay_and_40pct_loss(
    lossy_long_delay,
):
    sc, log = lossy_long_delay
    m = sc["metrics"]
    assert m["collisions"] == 0 and m["min_separation_m"] >= 0.5
    assert m["decisions"] == 2 and m["decisions_undelivered"] == 0
    for entry in log["decisions"]:
        # stamped ahead by more than the one-way delay, and held by every other vehicle in time
        assert entry["lead_s"] > 2.0
        assert entry["on_time"] == 3 and entry["replayed"] == 0
    assert m["decisions_applied_by_replay"] == 0 and m["decisions_applied_on_time"] == 6
    assert m["decision_lead_max_s"] <= 6.0 + 1e-9  # decision_making.lead_max_s
    assert m["replica_divergence_max_m"] == 0


def test_a_first_decision_before_any_latency_is_measured_is_on_time_under_2s_and_40pct():
    # seed 10: the investigate order leaves at 3.8 s, before any round trip; its early copies
    # spread over the whole 6 s lead (the last one could not arrive in time) and vehicle 2
    # replayed it 2 s late, cutting through a teammate (0.08 m)
    sc, log = _run("target-detection", seed=10, delay_s=2.0, loss="0.4")
    m = sc["metrics"]
    assert m["collisions"] == 0 and m["min_separation_m"] >= 0.5
    first = log["decisions"][0]
    assert first["lead_s"] == 6.0 and first["on_time"] == 3 and first["replayed"] == 0


def test_bandwidth_saving_at_least_100x_under_20pct_loss():
    sc, _ = _run("target-detection", seed=202, delay_s=1.0, loss="0.2")
    m = sc["metrics"]
    assert m["decisions_undelivered"] == 0 and m["retransmissions"] + m["acks"] > 0
    assert m["bandwidth_saving"] >= 100, m["comm_bytes"]


@pytest.mark.parametrize("seed", [2, 4, 12, 7])
def test_bandwidth_saving_100x_under_20pct_loss_at_seeds_that_fell_short(seed):
    """Seeds 2 and 4 saved 97.8x and 94.3x (626 and 649 B) while decisions, reports and
    repair copies sent the run id (4 B each) that the tag authenticates anyway; seed 12 saved
    95.0x (644 B) without cumulative acks: vehicle 4's acks of the investigate order were lost
    and it was repaired to vehicle 4 for 20 s after vehicle 4 had acknowledged the regroup.
    Seed 7 saved 94.0x (651 B) while all 3 early copies of a decision left before any ack
    could be back: the last one now follows the first acks (lead 3 D + 3 ticks) and goes
    only to the vehicles that have not acknowledged (485 B)."""
    sc, _ = _run("target-detection", seed=seed, delay_s=1.0, loss="0.2")
    m = sc["metrics"]
    assert m["decisions_undelivered"] == 0
    assert m["bandwidth_saving"] >= 100, m["comm_bytes"]


@pytest.mark.parametrize("seed", [3, 10])
def test_bandwidth_saving_100x_under_20pct_loss_through_a_streak_of_lost_acks(seed):
    """Seeds 3 and 10 saved 91x and 84x (671 and 732 B): vehicle 4's acks to the Master were
    lost 4-6 times in a row and each cycle repaired a decision it held (27-35 B + a 17 B
    repeated ack).  A teammate that heard vehicle 4's ack relays it, and the early copies
    before any ack can return are the bare decision (7 B less each)."""
    sc, _ = _run("target-detection", seed=seed, delay_s=1.0, loss="0.2")
    m = sc["metrics"]
    assert m["decisions_undelivered"] == 0 and m["collisions"] == 0
    assert m["bandwidth_saving"] >= 100, m["comm_bytes"]


def test_bandwidth_saving_at_least_40x_under_50pct_loss():
    sc, _ = _run("target-detection", seed=301, delay_s=1.0, loss="0.5")
    m = sc["metrics"]
    assert m["decisions_undelivered"] == 0
    assert m["collisions"] == 0  # the old repair collided here (0.17 m)
    assert m["bandwidth_saving"] >= 40, m["comm_bytes"]  # old: 37x


def test_time_based_bursts_do_not_swallow_the_repair():
    # the row of the issue: seed 202, 1 s delay, bursts; with the burst state in time, copies
    # spread over seconds leave the burst and every decision arrives
    sc, _ = _run("target-detection", seed=202, delay_s=1.0, loss="ge:0.05,0.9,2s,10s")
    m = sc["metrics"]
    assert m["decisions"] == 2 and m["decisions_undelivered"] == 0
    assert m["replica_divergence_max_m"] == 0 and m["collisions"] == 0


@pytest.mark.parametrize(("seed", "on_time"), [(5, 3), (30, 2)])
def test_time_based_bursts_do_not_bring_two_vehicles_together(seed, on_time):
    """1 s delay, 2 s bursts: at seeds 5 and 30 the regroup's 2-3 early copies all left within
    1 s, inside one burst (lead 2.01 and 1.51 s); vehicles replayed it 2 s late and two came
    within 0.47 and 0.49 m.  The last early copy now leaves after the first acks are back
    (2 s later), to the vehicles that have not acknowledged.  At seed 30 the burst toward
    vehicle 3 outlasts that too: it still replays the regroup 2 s late (0.55 m apart)."""
    sc, log = _run("target-detection", seed=seed, delay_s=1.0, loss="ge:0.05,0.9,2s,10s")
    m = sc["metrics"]
    assert m["collisions"] == 0 and m["min_separation_m"] >= 0.5, m["min_separation_t_s"]
    assert m["decisions_undelivered"] == 0 and m["replica_divergence_max_m"] == 0
    regroup = log["decisions"][1]
    assert regroup["task"] == 3 and regroup["on_time"] == on_time, regroup["applied"]


@pytest.mark.parametrize("per", [None, "decision"])
@pytest.mark.parametrize(("seed", "duration"), [(24, 14.0), (7, 25.0)])
def test_first_decision_reaches_every_vehicle_on_time_at_40pct_loss_and_2s(seed, duration, per):
    """The old lead asked for 3 copies (the loss prior's mean, 20 %, one receiver at 2 %): at
    seed 24 (investigate order at 3.7 s, before any round trip) vehicle 4 missed all three and
    held it 3 s late, two vehicles came within 0.19 m at 11.8 s while its replica disagreed;
    at seed 7 (order at 15.6 s, lead 3 s) vehicle 3 held it 8 s late (0.19 m at 24.3 s).  The
    posterior predictive over the 3 receivers asks for 6: always (``lead_miss_per:
    decision``), or for the copies no ack can inform (``blind``, the default: at seed 24 no
    latency is measured yet, at seed 7 a 2 s round trip plus the last copy's way is more than
    the 6 s ``lead_max_s``)."""
    sc, log = _run("target-detection", per, seed=seed, delay_s=2.0, loss="0.4", duration_s=duration)
    m = sc["metrics"]
    assert m["collisions"] == 0 and m["min_separation_m"] >= 0.5, m["min_separation_t_s"]
    first = log["decisions"][0]
    assert first["on_time"] == 3 and first["replayed"] == 0, first["applied"]


@pytest.mark.parametrize("per", [None, "decision"])
@pytest.mark.parametrize("seed", [401, 402])
def test_auto_lead_on_time_at_40pct_loss_and_2s_at_further_seeds(seed, per):
    sc, log = _run("target-detection", per, seed=seed, delay_s=2.0, loss="0.4", duration_s=30)
    m = sc["metrics"]
    assert m["collisions"] == 0 and m["min_separation_m"] >= 0.5
    assert m["decisions_applied_by_replay"] == 0 and m["replica_divergence_max_m"] == 0
    assert all(e["replayed"] == 0 for e in log["decisions"])


@pytest.mark.parametrize("seed", [21, 28])
def test_every_vehicle_on_time_at_50pct_loss_and_2s(seed):
    """The issue's 40-50 % / 2 s row at two seeds where the old default (3 copies, the prior's
    mean) collided: the investigate order reached one vehicle after its stamp.  With the
    blind count (the default) every decision is held by every vehicle before its stamp."""
    sc, log = _run("target-detection", seed=seed, delay_s=2.0, loss="0.5", duration_s=30)
    m = sc["metrics"]
    assert m["collisions"] == 0 and m["min_separation_m"] >= 0.5, m["min_separation_t_s"]
    assert m["decisions_applied_by_replay"] == 0 and m["replica_divergence_max_m"] == 0
    assert all(e["on_time"] == 3 for e in log["decisions"]), log["decisions"]


@pytest.mark.parametrize("seed", [1, 2])
def test_quadrotor_team_decisions_on_time_at_40pct_loss_and_2s(seed):
    """target-detection-quadrotor stamped its decisions when it issued them: every receiver
    replayed them, 2-10 s late, and at 28 of seeds 1-40 two quadrotors came closer than 0.5 m
    (seeds 1 and 2 among them).  With ``lead_s: auto`` every vehicle holds them in time."""
    sc, log = _run("target-detection-quadrotor", seed=seed, delay_s=2.0, loss="0.4", duration_s=30)
    m = sc["metrics"]
    assert m["collisions"] == 0 and m["min_separation_m"] >= 0.5, m["min_separation_t_s"]
    assert m["decisions_applied_by_replay"] == 0 and m["replica_divergence_max_m"] == 0
    assert all(e["replayed"] == 0 and e["lead_s"] > 2.0 for e in log["decisions"])


@pytest.mark.parametrize(
    ("seed", "delay", "loss"),
    [(17, 1.0, "0.2"), (21, 1.0, "0.2"), (1, 2.0, "0.4"), (3, 2.0, "0.4"), (8, 2.0, "0.4")],
)
def test_pointmass_team_holds_up_under_loss(seed, delay, loss):
    """target-detection-pointmass stamped its decisions when it issued them: at 20 % / 1 s
    seeds 17 and 21 collided (every receiver replayed both decisions); at 40 % / 2 s seeds 1
    and 3 stopped on a singular Theta_r (a returning investigator's compensator).  Stamped
    ahead, with the pair's transit over 12 s (the lead starts it later) and its return over
    14 s, they keep 0.5 m and track within the mission's 0.3 m (seed 8 at 40 % / 2 s still
    collided with the 10 s return: a regroup delayed by loss starts far from the team)."""
    sc, log = _run("target-detection-pointmass", seed=seed, delay_s=delay, loss=loss)
    m = sc["metrics"]
    assert "failure" not in sc
    assert m["collisions"] == 0 and m["min_separation_m"] >= 0.5, m["min_separation_t_s"]
    assert m["tracking_rms_m"] <= 0.3 and m["saturation_violations"] == 0
    assert m["decisions"] == 2 and m["decisions_applied_by_replay"] == 0


@pytest.mark.parametrize(
    ("seed", "delay", "loss"), [(3, 1.0, "0.2"), (9, 1.0, "0.2"), (1, 2.0, "0.4"), (4, 2.0, "0.4")]
)
def test_position_only_team_holds_up_under_loss(seed, delay, loss):
    """target-detection-position-only (an observer in every loop) at 20 % / 1 s: seeds 3 and
    9 collided (decisions stamped when issued, replayed by every receiver); at 40 % / 2 s
    seeds 1 and 4 stopped on a singular Theta_r, and with the lead alone they still did: a
    regroup that loss had delayed sent the investigators back from far behind the team in
    10 s.  With the lead, the 12 s transit and the 14 s return the runs complete, apart."""
    sc, log = _run("target-detection-position-only", seed=seed, delay_s=delay, loss=loss)
    m = sc["metrics"]
    assert m["collisions"] == 0 and m["min_separation_m"] >= 0.5, m["min_separation_t_s"]
    assert m["saturation_violations"] == 0 and m["decisions"] == 2
    assert m["decisions_applied_by_replay"] == 0 and m["replica_divergence_max_m"] == 0


@pytest.mark.parametrize("seed", [8, 13])
def test_auv_team_keeps_apart_at_40pct_loss_and_2s(seed):
    """auv-target-detection (SQUID-2 AUVs) stamped its decisions when it issued them: at 40 %
    loss / 2 s every receiver replayed them and at 8 of seeds 1-40 two AUVs came closer than
    0.5 m (seeds 8 and 13 among them).  Stamped ahead, returning over 70 s."""
    sc, log = _run("auv-target-detection", seed=seed, delay_s=2.0, loss="0.4")
    m = sc["metrics"]
    assert m["collisions"] == 0 and m["min_separation_m"] >= 0.5, m["min_separation_t_s"]
    assert m["tracking_rms_m"] <= 0.3 and m["decisions"] == 2
    assert m["decisions_applied_by_replay"] == 0 and m["replica_divergence_max_m"] == 0
