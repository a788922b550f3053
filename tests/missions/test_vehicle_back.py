"""A vehicle declared lost and then heard again is declared back (issue 14, item 5).

formation-delay (4 vehicles, spread to 2 m at 15 s) over a lossless 0.5 s link, with a
``vehicle_lost`` and a ``vehicle_back`` rule; vehicle 3 (or the Master, 1) has no link from
20 s to 30 s.  Its teammates see it lost at 22 s (lease 2 s) and declare it lost; at 30 s it
reports its state, and the authority declares it back (lead 0.5 s), sending it the log.
"""

from pathlib import Path

import numpy as np
import pytest

from refswarm.agents.plan import rejoin_distance
from refswarm.missions.build import build
from refswarm.missions.loader import load
from refswarm.missions.runner import run
from refswarm.missions.schema import ActionSpec, OutageSpec, RuleSpec, TaskSpec
from refswarm.missions.scoring import canonical, score

LIB = Path(__file__).resolve().parents[2] / "missions" / "library"
LOST, BACK = 8, 9
DURATION = 40.0


def _mission(
    vehicle: int, mode: str, history_s: float = 30.0, outage=(20.0, 30.0), *more, lead_s=0.5
):
    mission, lines, source = load(LIB / "formation-delay.yaml")
    tasks = [
        *mission.tasks,
        TaskSpec(
            number=LOST, name="lost", actions=[ActionSpec(vehicles="payload", deactivate=True)]
        ),
        TaskSpec(
            number=BACK, name="back", actions=[ActionSpec(vehicles="payload", reactivate=True)]
        ),
    ]
    rules = [
        *mission.rules,
        RuleSpec(on="vehicle_lost", task=LOST),
        RuleSpec(on="vehicle_back", task=BACK, lead_s=lead_s),
    ]
    cuts = [OutageSpec(vehicle=vehicle, from_s=a, to_s=b) for a, b in (outage, *more)]
    link = mission.link.model_copy(update={"delay_s": 0.5, "outages": cuts, "lease_s": 2.0})
    dm = mission.decision_making.model_copy(update={"mode": mode})
    update = {"duration_s": DURATION, "history_s": history_s, "tasks": tasks, "rules": rules}
    update |= {"link": link, "decision_making": dm}
    return mission.model_copy(update=update), lines, source


def _run(*args, **kw):
    result = run(build(*_mission(*args, **kw)))
    sc, log = score(result)
    return result, sc["metrics"], log["decisions"]


@pytest.mark.parametrize("mode", ["centralized", "decentralized"])
@pytest.mark.parametrize("history_s", [30.0, 5.0], ids=["replay", "rebuild"])
def test_a_vehicle_cut_off_past_the_lease_is_declared_back_and_rejoins(mode, history_s):
    result, m, decisions = _run(3, mode, history_s)
    lost = [e for e in decisions if e["task"] == LOST]
    back = [e for e in decisions if e["task"] == BACK]
    assert [e["vehicles"] for e in lost] == [[3]] and [e["vehicles"] for e in back] == [[3]]
    (b,) = back
    assert b["issuer"] == 1 and 30.0 <= b["stamp_s"] <= 31.5
    # every vehicle holds it, the returner too, and all by its stamp
    assert sorted(b["applied"]) == ["1", "2", "3", "4"] and b["on_time"] == 3
    # the returner caught up with the loss it missed: by replay, or by a rebuild from the start
    status = lost[0]["applied"]["3"]["status"]
    assert status == ("rebuilt" if history_s < 20 else "replayed")
    assert m["vehicles_back"] == 1 and m["decisions"] == 3
    assert m["decisions_undelivered"] == 0
    assert m["replicas_bit_identical"] and m["replica_divergence_max_m"] == 0
    assert m["collisions"] == 0
    for v in result.scenario.vehicles:
        assert v.replica.state.active.all() and not v.decider.lost
    # it really rejoined: pair forces with it act again, the spread triangle became a rhombus
    assert 1.8 <= m["final_min_separation_m"] <= 2.2
    # its reference restarted at its reported state (velocity as reported), and no setpoint
    # jumped: the returner's moved at most 1.6 m/s (0.16 m per 0.1 s sample; the old reset
    # without clearing the cores moved it at 4.7 m/s)
    X = canonical(result)[0].state_at(b["stamp_tick"])
    assert np.array_equal(X[2, 2:], np.array(b["point"][2:]))
    assert np.linalg.norm(X[2, :2] - np.array(b["point"][:2])) < 1.0
    sp = np.array(result.recorder.setpoint)
    assert np.linalg.norm(np.diff(sp[:, 2], axis=0), axis=-1).max() < 0.17


@pytest.mark.parametrize("mode", ["centralized", "decentralized"])
def test_the_master_cut_off_is_declared_lost_and_back_and_gets_its_authority_back(mode):
    result, m, decisions = _run(1, mode)
    by_task = {e["task"]: e for e in decisions}
    # vehicle 2 held the authority while the Master was lost, and declared it back
    assert by_task[LOST]["issuer"] == 2 and by_task[BACK]["issuer"] == 2
    assert by_task[BACK]["vehicles"] == [1]
    assert all(v.decider.master == 1 for v in result.scenario.vehicles)
    assert m["vehicles_back"] == 1 and m["replicas_bit_identical"] and m["collisions"] == 0


def test_between_learning_of_its_loss_and_its_return_the_returner_holds_its_offset():
    """Declared back 3 s ahead: from 31.0 s (the loss reaches it) to 33.5 s its own reference
    is inactive, on the cloud's centre; its setpoint keeps its offset instead of decaying
    onto it (without the hold: 1.03 m from a teammate and 2.4 m/s; with it 1.27 m, 1.54 m/s)."""
    result, m, decisions = _run(3, "centralized", lead_s=3.0)
    assert m["vehicles_back"] == 1 and m["replicas_bit_identical"] and m["collisions"] == 0
    T = np.array(result.recorder.ticks) * 0.01
    A = np.array(result.recorder.actual)[:, :, :2]
    sp = np.array(result.recorder.setpoint)[:, 2]
    w = (T >= 30.5) & (T <= 36.0)
    gap = np.linalg.norm(A[:, [2]] - np.delete(A, 2, axis=1), axis=-1).min(axis=1)
    assert gap[w].min() > 1.2
    assert np.linalg.norm(np.diff(sp, axis=0), axis=-1)[w[1:]].max() < 0.17


def test_a_vehicle_lost_and_back_twice():
    # out 10-16 s and 24-30 s: each loss lifts the return's guard and each return the loss's
    result, m, decisions = _run(3, "decentralized", 30.0, (10.0, 16.0), (24.0, 30.0))
    seq = [(e["task"], round(e["stamp_s"], 1)) for e in decisions if e["task"] != 2]
    assert seq == [(LOST, 12.0), (BACK, 17.0), (LOST, 26.0), (BACK, 31.0)]
    assert m["vehicles_back"] == 2 and m["replicas_bit_identical"] and m["collisions"] == 0
    assert all(v.replica.state.active.all() for v in result.scenario.vehicles)


def test_an_outage_shorter_than_the_lease_declares_nobody_lost():
    # 1.5 s without link: repair covers it; the back report finds no loss to undo
    result, m, decisions = _run(3, "centralized", outage=(20.0, 21.5))
    assert [e["task"] for e in decisions] == [2]
    assert m["vehicles_back"] == 0 and m["replicas_bit_identical"]


def test_the_reference_restarts_clear_of_the_teammates_cores():
    # a returner reported 0.3 m from a teammate's reference: it restarts 0.89 m away (the
    # distance at which the compact pair law repels with 1 m/s^2), radially
    from refswarm.agents.plan import clear_of

    others = np.array([[0.0, 0.0], [5.0, 0.0]])
    r = rejoin_distance(-0.5, 0.5)
    assert 0.88 < r < 0.90
    p = clear_of(np.array([0.3, 0.0]), others, [r, r])
    assert np.allclose(p, [r, 0.0])
    assert np.array_equal(clear_of(np.array([2.0, 1.0]), others, [r, r]), [2.0, 1.0])


def test_target_detection_an_investigator_back_has_no_role_and_the_mission_goes_on():
    """Decision stated in docs/ch10-cooperative.md §1.8: a returner rejoins the survey (the
    bundled ``back`` task); it is not an investigator again, so the regroup does not wait for
    it (investigator 2 cut off from 6 s to 10 s, back at 10.5 s; 3 reaches the target)."""
    mission, lines, source = load(LIB / "target-detection.yaml")
    link = mission.link.model_copy(
        update={"outages": [OutageSpec(vehicle=2, from_s=6.0, to_s=10.0)]}
    )
    sc, log = score(
        run(build(mission.model_copy(update={"duration_s": 30.0, "link": link}), lines, source))
    )
    m = sc["metrics"]
    tasks = [(e["task"], e["vehicles"]) for e in log["decisions"]]
    assert (2, [3, 2]) in tasks and (4, [2]) in tasks and (5, [2]) in tasks
    assert (3, [3, 2]) in tasks  # the regroup came without the returner's report
    assert m["vehicles_back"] == 1 and m["replicas_bit_identical"]
    assert m["decisions_undelivered"] == 0


def test_the_return_over_zenoh_ends_as_in_process(tmp_path):
    """The same outage, each vehicle its own process over Zenoh: presence lapses and comes
    back from the same schedule, vehicle 3 reports, is declared back and gets the log over
    the team channel; the run ends with the in-process run's results, bit for bit (the
    wall-clock metrics aside)."""
    from refswarm.missions.launcher import LaunchOptions, run_processes
    from refswarm.missions.loader import dump_yaml
    from tests.missions.zenoh_helpers import strip, vehicle_processes

    mission, lines, source = _mission(3, "centralized")
    path = tmp_path / "back.yaml"
    path.write_text(dump_yaml(mission.model_dump(mode="json", by_alias=True, exclude_none=True)))
    res, fig = run_processes(path, None, LaunchOptions(log_dir=tmp_path / "logs"))
    assert vehicle_processes(fig["run_id"]) == []
    sc, log = score(res)
    m, ref = sc["metrics"], score(run(build(*load(path))))[0]["metrics"]
    assert m["vehicles_back"] == 1 and m["replicas_bit_identical"] and m["collisions"] == 0
    back = [e for e in log["decisions"] if e["task"] == BACK]
    assert len(back) == 1 and sorted(back[0]["applied"]) == ["1", "2", "3", "4"]
    assert strip(sc) == strip({"metrics": ref})


def test_the_authority_declares_back_only_a_lost_vehicle_with_a_usable_state():
    """The decision rule itself, on vehicle 1's replica: no return for a vehicle not lost, nor
    for a state that is not finite; a return is stamped after the loss (even a loss stamped
    ahead) and carries the reported state moved on at its velocity to the stamp."""
    from refswarm.agents.decisions import LocalEvent
    from refswarm.comms.messages import EVENT_VEHICLE_BACK, Decision

    scn = build(*_mission(3, "centralized"))
    v1 = scn.vehicles[0]
    dm, rep = v1.decider, v1.replica
    seq = iter(range(1, 100)).__next__

    def back(point, k=100):
        dm.post(LocalEvent(EVENT_VEHICLE_BACK, 3, k - 10, 3, point))
        return [d for d in dm.decide(k, rep, seq) if d.task == BACK]

    good = (1.0, 2.0, 0.5, -1.0)
    assert back(good) == []  # 3 was never declared lost
    rep.insert(Decision(1, 50, LOST, 200, 3, None, (3,)))  # lost, stamped ahead at 2 s
    assert back((float("nan"), 2.0, 0.5, -1.0)) == []
    assert back((1.0, 2.0, 0.5, 1e39)) == []
    (d,) = back(good)
    # not at 100 + the 0.5 s lead (150), but after the loss; reported at tick 90: 1.11 s on
    assert d.tick == 201 and d.vehicles == (3,)
    assert np.allclose(d.point, (1.0 + 0.5 * 1.11, 2.0 - 1.11, 0.5, -1.0), atol=1e-6)
