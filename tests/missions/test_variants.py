"""Smaller scenarios: vehicle loss and re-forming (docs/ch10-cooperative.md §3.4), 3-D teams, replica checksums."""

import numpy as np

from refswarm.missions.build import build
from refswarm.missions.loader import parse
from refswarm.missions.runner import run
from refswarm.missions.scoring import score

LOSS = """\
name: loss
duration_s: 45
seed: 1
team:
  vehicles: [{id: 1, role: master}, {id: 2}, {id: 3}, {id: 4}]
trajectories:
  path: {type: line, origin: [0, 0], velocity: [1, 0]}
tasks:
  - {number: 1, name: compact, actions: [{vehicles: all, trajectory: path}]}
  - {number: 2, name: spread, actions: [{vehicles: all, beta: 2048, ramp_s: 3}]}
  - {number: 4, name: lost, actions: [{vehicles: payload, deactivate: true}]}
rules:
  - {at_s: 5, task: 2}
  - {on: vehicle_lost, task: 4}
failures:
  - {vehicle: 4, at_s: 25}
link: {delay_s: 0.5}
"""


def _run(text, **kw):
    mission, lines = parse(text, "inline.yaml")
    scn = build(mission, lines, "inline.yaml")
    for k, v in kw.items():
        setattr(scn, k, v)
    res = run(scn)
    return score(res)[0], res


def test_vehicle_loss_is_a_decision_and_the_survivors_reform():
    sc, res = _run(LOSS)
    m = sc["metrics"]
    assert m["vehicles_lost"] == 1 and m["decisions"] == 2
    assert m["decisions_undelivered"] == 0 and m["replicas_bit_identical"] is True
    live = [v for v in res.scenario.vehicles if not v.lost]
    state = live[0].replica.state
    assert not state.active[3] and state.active[:3].all()
    # survivors re-form a triangle with the spread spacing (docs/ch10-cooperative.md §3.4: >= 1.8 m after 10 s)
    X = live[0].replica.X[:3, :2]
    d = np.linalg.norm(X[:, None] - X[None], axis=-1)[np.triu_indices(3, 1)]
    assert d.min() >= 1.8
    assert m["final_min_separation_m"] >= 1.8


def test_three_dimensional_team():
    text = (
        LOSS.replace("duration_s: 45", "duration_s: 20\ndim: 3")
        .replace("velocity: [1, 0]", "velocity: [1, 0, -0.2]")
        .replace("origin: [0, 0]", "origin: [0, 0, 0]")
    )  # every vector has dim numbers
    text = text.split("failures:")[0] + "link: {delay_s: 0.5}\n"
    sc, res = _run(text)
    m = sc["metrics"]
    assert m["replicas_bit_identical"] is True and m["min_separation_m"] >= 0.5
    z = res.recorder.actual[-1][:, 2]
    assert np.all(z < -3.0)  # moved down along z with the desired path


def test_checksums_expose_the_delay_window_and_then_agree():
    text = LOSS.split("failures:")[0] + "link: {delay_s: 5.0}\nchecksum_period_s: 2.0\n"
    sc, res = _run(text)
    m = sc["metrics"]
    assert m["checksum_mismatches"] > 0  # slaves' pre-receipt states differ from the Master's
    assert m["replicas_bit_identical"] is True
    quiet = LOSS.split("failures:")[0] + "link: {delay_s: 0.0}\nchecksum_period_s: 2.0\n"
    sc0, res0 = _run(quiet)
    assert sc0["metrics"]["checksum_mismatches"] == 0
    assert sum(v.checksums_compared for v in res0.scenario.vehicles) > 0


def test_lead_time_stamps_in_the_future_so_no_replay_is_needed():
    base = LOSS.split("failures:")[0]
    text = base.replace("{at_s: 5, task: 2}", "{at_s: 5, task: 2, lead_s: 1.0}")
    sc, res = _run(text + "link: {delay_s: 0.5}\n")
    statuses = {r.status for v in res.scenario.vehicles for r in v.applied if r.task == 2}
    assert statuses == {"pending"}  # every vehicle had it before its stamp (6 s)
    stamps = {r.stamp for v in res.scenario.vehicles for r in v.applied if r.task == 2}
    assert stamps == {600}
    assert sc["metrics"]["replicas_bit_identical"] is True


def test_ablation_without_time_stamps_leaves_the_replicas_disagreeing():
    """Spec §5 (diagnostic): applying the 5 s-late order at receipt instead of at its stamp
    lengthens the window and leaves a permanent discrepancy (spec: 1.4 cm at 40 s)."""
    from refswarm.missions.rundir import LIBRARY

    text = (LIBRARY / "formation-delay.yaml").read_text()
    with_stamp, _ = _run(text)
    sc, res = _run(text.replace("observer: 1", "observer: 1\nablation_ignore_stamps: true"))
    a, b = with_stamp["metrics"], sc["metrics"]
    assert a["replicas_bit_identical"] is True and a["replica_divergence_max_m"] == 0.0
    assert b["replicas_bit_identical"] is False and b["replica_divergence_max_m"] > 1e-3
    assert b["tracking_transient_end_s"] >= a["tracking_transient_end_s"]
