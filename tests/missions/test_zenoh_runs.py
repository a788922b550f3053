"""Missions over Zenoh with one real process per vehicle (no mocks): agreement with the
in-process transport, faults (killed and frozen vehicles, the Master killed, Ctrl-C), a
foreign session's forged / replayed / malformed traffic, and a vehicle that cannot start.

Every test checks that no ``refswarm vehicle`` process of its run is left behind.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh  # noqa: F401  (a hard dependency: a broken install fails, never skips)

from refswarm.comms.messages import Codec, Decision
from refswarm.comms.thread_slice import (
    DEFAULT_SLICE_US,
    ZENOH_THREAD_PREFIXES,
    custom_slices_supported,
    get_slice_ns,
)
from refswarm.comms.zenoh_session import ZenohBus
from refswarm.comms.zenoh_transport import make_frame
from refswarm.missions.build import Overrides
from refswarm.missions.launcher import LaunchError
from refswarm.missions.rundir import LIBRARY, bundled
from refswarm.missions.scoring import canonical, score
from tests.missions.conftest import run_bundled
from tests.missions.zenoh_helpers import (
    ROOT,
    alive,
    cpu_hog,
    inproc,
    launched_vehicles,
    run_zenoh,
    strip,
    unique_run_id,
    vehicle_processes,
    wait_until,
)


def _inproc(name, ov):
    return inproc(name, ov)


def test_the_readme_mission_over_zenoh_passes_and_equals_inproc(tmp_path):
    sc, log, res, fig = run_zenoh("target-detection", tmp=tmp_path)
    ref, ref_log, ref_res = run_bundled("target-detection")
    assert sc["passed"], {k: c for k, c in sc["criteria"].items() if not c["passed"]}
    assert strip(sc) == strip(ref) and log == ref_log
    for a, b in zip(res.recorder.views, ref_res.recorder.views, strict=True):
        assert np.array_equal(a, b)


def test_zenoh_and_inproc_agree_under_40_percent_loss_and_2_s_delay(tmp_path):
    """Same seed, same score.json metrics (all but wall clock) and the same telemetry;
    every decision reaches every vehicle despite 40 % loss and a 2 s delay."""
    # seed 101: at the mission's seed 7 both detection reports are lost three times in a row
    # and the order (stamped ahead by its measured lead) is still being repaired at 20 s
    ov = Overrides(seed=101, delay_s=2.0, loss=0.4, duration_s=20.0)
    sc, log, res, fig = run_zenoh("target-detection", ov, tmp=tmp_path)
    ref, ref_log, ref_res = _inproc("target-detection", ov)
    assert strip(sc) == strip(ref)
    assert log == ref_log
    assert sc["passed"] == ref["passed"]
    m = sc["metrics"]
    assert m["decisions"] == 1 and m["decisions_undelivered"] == 0
    assert m["retransmissions"] > 0 and m["repair_give_ups"] == 0
    assert m["replicas_bit_identical"] is True
    for d in log["decisions"]:
        assert len(d["applied"]) == 4
    for a, b in zip(res.recorder.actual, ref_res.recorder.actual, strict=True):
        assert np.array_equal(a, b)
    assert fig["late_in_lockstep"] == 0 and fig["wait_timeouts"] == 0
    assert fig["batch_ticks"] == 50  # 0.5 s: the cap, shorter than the 2 s delay
    # the payload count is the in-process one; the frame is counted apart
    assert fig["handed_to_zenoh_bytes"] == m["comm_bytes"] + 25 * m["comm_messages"]


@pytest.mark.parametrize(
    "path", [p for p in bundled() if p.stem != "target-detection"], ids=lambda p: p.stem
)
def test_every_bundled_mission_over_zenoh_scores_as_in_process(path, tmp_path):
    """Each bundled mission's first 3 s over Zenoh give the in-process score.json, bit for
    bit (the full in-process runs pass their criteria: tests/missions/test_missions.py)."""
    ov = Overrides(duration_s=3.0)
    ref = _inproc(path.stem, ov)[0]
    sc, _, _, _ = run_zenoh(path.stem, ov, tmp=tmp_path)
    assert strip(sc) == strip(ref)


def test_a_speculative_batch_rolled_back_reruns_to_the_in_process_bits(tmp_path):
    """With a 0.1 s link the launcher runs 50-tick batches speculatively; the Master's order
    at 2 s is sent inside one and due inside it, so every vehicle rolls back to its
    checkpoint (which shares the replica's history ring, wrapped by then: 1.5 s) and runs
    again.  The run scores as in-process, and every replica's history is the in-process one,
    bit for bit.  (The re-run overwrites the slots the journal puts back before anything
    reads them; the write-back itself: tests/agents/test_replica.py.)"""
    import yaml

    from refswarm.missions.build import build
    from refswarm.missions.launcher import LaunchOptions, run_processes
    from refswarm.missions.loader import load
    from refswarm.missions.runner import run
    from tests.missions.test_scale import ideal_team

    path = tmp_path / "four.yaml"
    mission = ideal_team(4, 3.5)
    mission["history_s"] = 1.5
    mission["rules"][0]["at_s"] = 2.0
    path.write_text(yaml.safe_dump(mission))
    res, fig = run_processes(path, None, LaunchOptions(log_dir=tmp_path / "logs"))
    assert vehicle_processes(fig["run_id"]) == []
    assert fig["vehicles_crashed"] == []
    assert fig["clock"]["speculative"] >= 2 and fig["clock"]["rolled_back"] >= 1
    mission, lines, _ = load(path)
    ref = run(build(mission, lines, str(path), Overrides()))
    assert strip(score(res)[0]) == strip(score(ref)[0])
    for v, w in zip(res.scenario.vehicles, ref.scenario.vehicles, strict=True):
        k0, k1 = v.replica.k0, v.replica.k
        assert k1 == w.replica.k and k1 - k0 == 150
        assert np.array_equal(v.replica.history(k0, k1), w.replica.history(k0, k1))


def test_a_replica_that_is_not_the_canonical_one_is_asked_for_its_history(tmp_path):
    """At the end of a run the vehicles send their summaries with the digest of their replica
    history, not the history (64 teammates over 10 s: 2 MB each).  The launcher takes the
    canonical history where the digests agree; here the receivers apply the Master's
    late order at receipt (the stamp-free ablation), so replicas are not the canonical one,
    and the launcher asks exactly those vehicles for their histories (the ones that differ
    in the in-process run), again when the first answer is lost: the score, the divergence
    included, is the in-process one."""
    import yaml

    from refswarm.missions.build import build
    from refswarm.missions.launcher import LaunchOptions, run_processes
    from refswarm.missions.loader import load
    from refswarm.missions.runner import run
    from tests.missions.test_scale import ideal_team

    mission = ideal_team(4, 3.0)
    mission["ablation_ignore_stamps"] = True
    mission["rules"][0]["lead_s"] = 0.02  # stamped 2 ticks ahead, it arrives 10 ticks after
    path = tmp_path / "four.yaml"
    path.write_text(yaml.safe_dump(mission))
    # and each vehicle's first answer is lost in transit (fault injection): asked again
    lose = {v: ["--drop-history-once"] for v in (1, 2, 3, 4)}
    opts = LaunchOptions(log_dir=tmp_path / "logs", extra_args=lose)
    res, fig = run_processes(path, None, opts)
    assert vehicle_processes(fig["run_id"]) == []
    assert fig["vehicles_crashed"] == [] and fig["uncollected"] == []
    assert max(fig["clock"]["summary_bytes"]) < 8_000  # the history (38 kB) came apart
    m, lines, _ = load(path)
    inproc_res = run(build(m, lines, str(path), Overrides()))
    canon = canonical(inproc_res)[0]
    differ = [
        v.id
        for v in inproc_res.scenario.vehicles
        if not np.array_equal(v.replica.history(0, 300), canon.history(0, 300))
    ]
    assert differ and fig["clock"]["histories_asked"] == differ
    ref = score(inproc_res)[0]
    sc = score(res)[0]
    assert sc["metrics"]["replicas_bit_identical"] is False
    assert sc["metrics"]["replica_divergence_max_m"] > 1e-4
    assert strip(sc) == strip(ref)


def test_ctrl_c_while_the_summaries_come_in_still_scores_every_vehicle(tmp_path, monkeypatch):
    """A SIGINT to the launcher just as it starts collecting the summaries of a finished run
    (they come without their replica histories): the rest is collected the same way, the
    histories come from the canonical replica, and the interrupted run scores every vehicle
    (nothing null, no traceback) with every process gone."""
    import yaml

    from refswarm.missions import launcher
    from refswarm.missions.launcher import LaunchOptions, run_processes
    from tests.missions.test_scale import ideal_team

    gather = launcher._gather
    calls = []

    def ctrl_c_first(*args, **kwargs):
        if not calls:
            os.kill(os.getpid(), signal.SIGINT)  # the launcher's flag-only handler takes it
        calls.append(args[4])  # the kind of message gathered
        return gather(*args, **kwargs)

    monkeypatch.setattr(launcher, "_gather", ctrl_c_first)
    path = tmp_path / "four.yaml"
    path.write_text(yaml.safe_dump(ideal_team(4, 2.0)))
    before = signal.getsignal(signal.SIGINT)
    try:
        res, fig = run_processes(path, None, LaunchOptions(log_dir=tmp_path / "logs"))
    finally:
        signal.signal(signal.SIGINT, before)  # an interrupted run leaves its handlers
    assert vehicle_processes(fig["run_id"]) == []
    assert fig["interrupted"] and calls[:2] == ["summary", "summary"]
    assert fig["uncollected"] == [] and fig["summaries_ahead"] == []
    sc = score(res)[0]
    assert sc["metrics"]["replicas_bit_identical"] is True
    assert sc["metrics"]["vehicles"] == 4


def _fault(victim: int, at_tick: int, sig: int):
    state = {}

    def on_started(team):
        state["team"] = team

    def progress(k, n, wall, info):
        now = time.monotonic()
        if "signalled" in state and "answered" not in state:
            state["answered"] = now - state["signalled"]
        if k >= at_tick and "signalled" not in state:
            os.kill(state["team"].procs[victim].pid, sig)
            state["signalled"] = time.monotonic()

    return state, on_started, progress


def test_an_answer_lost_in_transit_is_asked_for_again_not_taken_for_a_death(tmp_path):
    """Vehicle 2's ground truth of batch 3 is lost once (fault injection, as a message lost in
    transit): after half the deadline the launcher sends that tick again to the vehicles it
    lacks an answer from, vehicle 2 sends the same answer again, nobody is lost, and the run
    scores exactly as in process.  The old launcher declared vehicle 2 lost at the deadline
    (an idle process: the false loss of the 64-vehicle run, docs/control-plane.md)."""
    ov = Overrides(duration_s=6.0)
    drop = {2: ["--drop-truth-of-batch", "3"]}
    sc, log, res, fig = run_zenoh("target-detection", ov, tmp=tmp_path, extra_args=drop)
    assert fig["vehicles_crashed"] == [], fig["lost_because"]
    assert fig["clock"]["asked_again"] >= 1
    assert fig["clock"]["answered_when_asked_again"] >= 1
    ref, ref_log, _ = inproc("target-detection", ov)
    assert strip(sc) == strip(ref)
    assert log["decisions"] == ref_log["decisions"]


def test_a_frozen_vehicle_is_declared_lost_at_the_adaptive_deadline(tmp_path):
    """SIGSTOP of vehicle 3 at t = 5 s: the clock stops waiting once the batch's deadline
    (at least DEADLINE_MIN_S, growing with the batch times) has passed without an answer or
    any CPU use by the process; the team deactivates it, the mission completes."""
    from refswarm.missions.launcher import DEADLINE_MIN_S

    state, on_started, progress = _fault(3, 500, signal.SIGSTOP)
    ov = Overrides(duration_s=10.0)
    sc, log, res, fig = run_zenoh(
        "target-detection", ov, progress=progress, on_started=on_started, tmp=tmp_path
    )
    assert DEADLINE_MIN_S <= state["answered"] <= fig["clock"]["deadline_max_s"] + 1.0
    assert fig["lost_because"]["3"].startswith("no answer within")
    m = sc["metrics"]
    assert m["vehicles_lost"] == 1 and fig["vehicles_crashed"] == [3]
    lost = [d for d in log["decisions"] if d["task"] == 4]
    assert len(lost) == 1 and lost[0]["vehicles"] == [3] and lost[0]["issuer"] == 1
    assert m["decisions_undelivered"] == 0 and m["replica_divergence_max_m"] == 0.0
    assert m["collisions"] == 0
    assert res.recorder.alive[-1].tolist() == [True, True, False, True]


def test_the_master_killed_hands_authority_to_the_lowest_live_id(tmp_path):
    """SIGKILL of the Master (1) at t = 3 s, before the target is seen: vehicle 2 declares it
    lost and decides the investigation, and every live vehicle applies both."""
    state, on_started, progress = _fault(1, 300, signal.SIGKILL)
    ov = Overrides(duration_s=8.0)
    sc, log, res, fig = run_zenoh(
        "target-detection", ov, progress=progress, on_started=on_started, tmp=tmp_path
    )
    assert state["answered"] < 1.0
    m = sc["metrics"]
    assert m["vehicles_lost"] == 1 and fig["vehicles_crashed"] == [1]
    tasks = sorted((d["task"], d["issuer"]) for d in log["decisions"])
    assert tasks == [(2, 2), (4, 2)]
    for d in log["decisions"]:
        assert sorted(d["applied"]) == ["2", "3", "4"]
    assert m["decisions_undelivered"] == 0 and m["replica_divergence_max_m"] == 0.0
    assert not sc["passed"]  # a shortened mission: the regroup has not happened


def test_inproc_hand_over_gives_the_same_rule():
    """The hand-over rule is the vehicles' own (agents/), so the in-process run of a
    scheduled Master failure hands over the same way."""
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.runner import run

    path = LIBRARY / "target-detection.yaml"
    mission, lines, _ = load(path)
    from refswarm.missions.schema import FailureSpec

    mission = mission.model_copy(update={"failures": [FailureSpec(vehicle=1, at_s=3.0)]})
    scn = build(mission, lines, str(path), Overrides(duration_s=8.0))
    sc, log = score(run(scn))
    assert sorted((d["task"], d["issuer"]) for d in log["decisions"]) == [(2, 2), (4, 2)]
    assert sc["metrics"]["decisions_undelivered"] == 0


def test_a_foreign_session_gets_nothing_applied_and_each_rejection_is_counted(tmp_path):
    """An outsider on the team's router publishes on team/**: a decision with a forged frame,
    a recorded team sample replayed verbatim, and malformed bytes.  Nothing is applied; each
    copy is counted (4 receivers each); everything else equals the clean in-process run."""
    state = {}

    def on_started(team):
        state["bus"] = bus = ZenohBus(state["run_id"], connect=[state["endpoint"]])
        state["recorded"] = []
        bus.session.declare_subscriber(
            bus.key("team/**"),
            lambda s: state["recorded"].append(
                (str(s.key_expr), s.payload.to_bytes(), s.attachment.to_bytes())
            ),
        )

    def progress(k, n, wall, info):
        bus = state["bus"]
        if k == 600 and state["recorded"]:
            key, payload, att = state["recorded"][0]
            bus.put(key.split("/", 2)[2], payload, attachment=att)  # replay
            fake = Codec(b"x" * 32, 0).encode(Decision(1, 99, 3, k + 100, 0, None, (2, 3)))
            bus.put("team/1", fake, attachment=make_frame(b"y" * 32, 1, 10**6, k, fake))
            bus.put("team/1", b"\x44\x00garbage")  # no frame at all

    from refswarm.comms.zenoh_session import EmbeddedRouter

    with EmbeddedRouter() as router:
        state["endpoint"] = router.endpoint
        state["run_id"] = run_id = unique_run_id("foreign-test")
        try:
            sc, log, _, _ = run_zenoh(
                "target-detection",
                Overrides(duration_s=8.0),
                progress=progress,
                on_started=on_started,
                tmp=tmp_path,
                connect=router.endpoint,
                run_id=run_id,
            )
        finally:
            if "bus" in state:
                state["bus"].close()
    m = sc["metrics"]
    assert m["rejected_replayed"] == 3  # the recorded sample's sender does not count itself
    assert m["rejected_forged"] == 4 and m["rejected_malformed"] == 4
    assert all(d["seq"] != 99 for d in log["decisions"])
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.runner import run

    path = LIBRARY / "target-detection.yaml"
    mission, lines, _ = load(path)
    ref = score(run(build(mission, lines, str(path), Overrides(duration_s=8.0))))[0]
    got, want = strip(sc), strip(ref)
    for k in ("rejected_replayed", "rejected_forged", "rejected_malformed"):
        got.pop(k)
        want.pop(k)
    assert got == want


def test_a_vehicle_started_by_hand_joins_the_team(tmp_path):
    """``refswarm vehicle`` with the documented arguments (as on another machine) takes the
    place of vehicle 4: same score as in-process."""
    from refswarm.comms.zenoh_session import EmbeddedRouter

    key = bytes(range(32))
    ov = Overrides(duration_s=5.0)
    run_id = unique_run_id("by-hand")
    with EmbeddedRouter() as router:
        env = dict(os.environ, PYTHONPATH=str(ROOT), REFSWARM_KEY=key.hex())
        cmd = [
            sys.executable,
            "-m",
            "refswarm",
            "vehicle",
            str(LIBRARY / "target-detection.yaml"),
        ]
        cmd += ["--id", "4", "--connect", router.endpoint, "--run-id", run_id, "--duration", "5"]
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        try:
            sc, _, _, fig = run_zenoh(
                "target-detection",
                ov,
                tmp=tmp_path,
                connect=router.endpoint,
                run_id=run_id,
                key=key,
                external=(4,),
                check=False,
            )
            assert proc.wait(10) == 0  # it leaves once the launcher has its summary
            assert vehicle_processes(run_id) == []
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(5)
    assert strip(sc) == strip(_inproc("target-detection", ov)[0])


def test_a_vehicle_that_cannot_start_fails_the_run_with_a_clear_message(tmp_path):
    t = time.monotonic()
    with pytest.raises(LaunchError, match=r"vehicle 2 exited with code 2 .*--bogus"):
        run_zenoh("target-detection", tmp=tmp_path, extra_args={2: ["--bogus"]})
    assert time.monotonic() - t < 30


def test_sigint_of_refswarm_run_stops_every_process_within_2_s(tmp_path):
    """--realtime: the 45-s mission takes 45 s of wall time on any machine, so the Ctrl-C
    about 2 s after every vehicle joined always interrupts it (in lockstep a machine faster
    than ~26x real time finished first and returned 0).  Stop time, the results written:
    the issue's 2 s.  The old launcher took 1.9-2.4 s, 1.65 s of it loading numba's JIT cache
    to score the run after its vehicles had gone; it now runs the vehicles' ahead-of-time
    kernels (and imports matplotlib only to draw): 0.25-0.7 s, 0.4 s with a CPU hog."""
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "refswarm", "run", "target-detection", "--quiet", "--realtime"]
        + ["--out", str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # a Ctrl-C would reach the group: here only the launcher
    )
    try:
        team = out / "logs" / "team.json"
        end = time.monotonic() + 60
        while time.monotonic() < end and not team.exists():  # every vehicle has joined
            time.sleep(0.05)
        time.sleep(0.2)
        pids = list(json.loads(team.read_text())["pids"].values())
        assert sorted(pids) == sorted(launched_vehicles(proc.pid))
        time.sleep(1.5)
        t = time.monotonic()
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(10)
        stop_s = time.monotonic() - t
        assert rc == 130, proc.stderr.read()
        assert stop_s < 2.0, stop_s
        print(f"Ctrl-C -> every process gone in {stop_s:.2f} s")
        for p in pids:
            assert not Path(f"/proc/{p}").exists() or _zombie(p)
        sc = json.loads((out / "score.json").read_text())
        assert sc["interrupted"] is True and sc["passed"] is False
        assert sc["metrics"]["duration_s"] > 0
        assert (out / "telemetry.csv").read_text().count("\n") > 4
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    except OSError:
        return True


def test_cli_run_defaults_to_zenoh():
    from refswarm.missions.cli import build_parser

    args = build_parser().parse_args(["run", "target-detection"])
    assert args.transport == "zenoh" and not args.realtime and args.zenoh_connect is None


def test_realtime_follows_the_wall_clock(tmp_path):
    """--realtime: the clock loop takes the mission's duration of wall time (not less), the
    team still agrees, and the wall-clock delivery latency of every message is recorded."""
    ov = Overrides(duration_s=5.0)
    slices: dict = {}

    def on_started(team) -> None:  # the threads carrying messages ask for a short slice
        for who, pid in [("launcher", os.getpid())] + [(v, p.pid) for v, p in team.procs.items()]:
            slices[who] = _zenoh_thread_slices(pid)

    sc, log, _, fig = run_zenoh(
        "target-detection", ov, tmp=tmp_path, realtime=True, on_started=on_started
    )
    if custom_slices_supported():
        assert len(slices) == 5
        for who, found in slices.items():
            assert len(found) >= 3 and set(found) == {DEFAULT_SLICE_US * 1000}, (who, found)
    m = sc["metrics"]
    # not less than the mission's duration is the property; above it only measures the load
    # (5.0-5.3 s here idle, 13.4 s beside a second test suite on 2 cores)
    assert 5.0 <= m["wall_s"] <= 30.0
    assert fig["realtime"] is True and fig["batch_ticks"] == 2
    assert m["decisions"] == 1 and m["decisions_undelivered"] == 0
    assert m["replica_divergence_max_m"] == 0.0
    lat = fig["delivery_latency_s"]["D"]
    # every receiver got the decision (3), and its early copies, sent as the bare decision
    # before any ack can return (docs/reliable-delivery.md), count as deliveries too
    assert lat["count"] >= 3 and 0 < lat["max"] < 0.5


def _zenoh_thread_slices(pid: int) -> list:
    """The scheduler slices (ns) of process ``pid``'s Zenoh runtime threads."""
    out = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            name = Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip()
        except OSError:
            continue
        if name.startswith(ZENOH_THREAD_PREFIXES):
            out.append(get_slice_ns(int(tid)))
    return out


def test_a_vehicle_stalled_for_1_5_s_on_a_loaded_machine_is_not_lost(tmp_path):
    """Starvation is not death: with both cores busy, vehicle 2 is stopped for 1.5 s (longer
    than the old 1 s liveliness lease, which declared it lost) and resumed.  Lockstep waits
    for it: no loss, the clean run's results bit for bit."""
    state: dict = {}

    def on_started(team):
        state["team"] = team

    def progress(k, n, wall, info):
        if k >= 300 and "stopped" not in state:
            pid = state["team"].procs[2].pid
            os.kill(pid, signal.SIGSTOP)
            state["stopped"] = True
            time.sleep(1.5)
            os.kill(pid, signal.SIGCONT)

    ov = Overrides(duration_s=6.0)
    with cpu_hog():
        sc, log, _, fig = run_zenoh(
            "target-detection", ov, progress=progress, on_started=on_started, tmp=tmp_path
        )
    assert state["stopped"]
    assert fig["vehicles_crashed"] == [] and sc["metrics"]["vehicles_lost"] == 0
    ref, ref_log, _ = _inproc("target-detection", ov)
    assert strip(sc) == strip(ref) and log == ref_log


def test_ctrl_c_of_the_process_group_twice_ends_all_cleanly_and_collects(tmp_path):
    """A terminal Ctrl-C reaches every process of the group; a second one follows during
    the clean-up.  Every process ends within 2 s, no log holds "internal error", and the
    interrupted score.json holds the collected decision and bytes (or null), never 0."""
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen(
        # --realtime: at 4.5 s of wall time the run is at about 4.5 s of its 45 s (in lockstep a
        # fast, idle machine finished the whole mission first and returned 0, not 130)
        [sys.executable, "-m", "refswarm", "run", "target-detection", "--quiet", "--realtime"]
        + ["--out", str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own group, as a terminal's foreground job
    )
    try:
        team = out / "logs" / "team.json"
        assert wait_until(team.exists, 180)
        pids = [proc.pid, *json.loads(team.read_text())["pids"].values()]
        # the target is detected at 3.6 s; the decision (lead_s: auto, at most lead_max_s = 6 s
        # before any latency is measured) is stamped by 9.6 s and applied by every vehicle then
        time.sleep(11.0)
        t = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.15)
        os.killpg(proc.pid, signal.SIGINT)
        rc = proc.wait(10)
        gone = wait_until(lambda: not any(alive(p) for p in pids[1:]), 2.0)
        took = time.monotonic() - t
        stderr = proc.stderr.read()
        assert rc == 130, stderr
        # the 2 s: measured 0.25-0.4 s, with or without a CPU hog (the old launcher
        # took 2.4 s, loading numba's JIT cache to score the run)
        assert gone and took < 2.0, took
        logs = [p.read_text() for p in (out / "logs").glob("vehicle-*.log")]
        assert len(logs) == 4
        assert all("internal error" not in text for text in [stderr, *logs])
        text = (out / "score.json").read_text()
        assert text.strip(), stderr  # once empty: a Ctrl-C inside its writing (now deferred)
        sc = json.loads(text)
        m = sc["metrics"]
        assert sc["interrupted"] is True and m["duration_s"] >= 4.1
        assert m["decisions"] in (1, None) and m["comm_bytes"] != 0
        assert m["vehicles_lost"] in (0, None)
        if m["decisions"] == 1:
            decisions = json.loads((out / "decisions.json").read_text())["decisions"]
            assert len(decisions) == 1 and len(decisions[0]["applied"]) == 4
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


def test_a_mission_over_mutual_tls_with_the_runs_credentials(tmp_path, monkeypatch):
    """docs/multi-machine.md's set-up on one machine: the launcher's router listens on
    ``tls/`` with a certificate and requires one from every session (mutual TLS) as well
    as the run's user/password; the team runs as over TCP."""
    from refswarm.comms.zenoh_security import TLS_CA_ENV, TLS_CERT_ENV, TLS_KEY_ENV
    from refswarm.comms.zenoh_session import free_tcp_endpoint
    from tests.comms.tls_helpers import make_certificates

    d = make_certificates(tmp_path / "tls")
    monkeypatch.setenv(TLS_CA_ENV, str(d / "ca.pem"))
    monkeypatch.setenv(TLS_CERT_ENV, str(d / "router.pem"))
    monkeypatch.setenv(TLS_KEY_ENV, str(d / "router.key"))
    listen = "tls/" + free_tcp_endpoint().split("/", 1)[1]
    ov = Overrides(duration_s=2.0)
    sc, _, _, fig = run_zenoh("target-detection", ov, tmp=tmp_path, listen=listen)
    assert fig["router"] == listen and fig["zenoh_auth"] is True
    assert strip(sc) == strip(_inproc("target-detection", ov)[0])


def test_a_launcher_stopped_for_3_s_loses_no_vehicle(tmp_path):
    """A starved launcher is not a dead one: ``refswarm run --realtime`` is SIGSTOPped for
    3 s mid-run (longer than the 2 s beat watchdog and the 2 s deadline) and resumed.  The
    old vehicles took the silence for their launcher's death and left (exit 1), and were
    then counted lost.  Now a vehicle its launcher started here waits while that launcher
    lives, and the launcher does not count its own stop against the vehicles: the run ends
    with no vehicle lost."""
    out = tmp_path / "run"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "refswarm", "run", "target-detection", "--quiet", "--realtime"]
        + ["--duration", "10", "--out", str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        assert wait_until((out / "logs" / "team.json").exists, 180)
        time.sleep(2.0)
        os.kill(proc.pid, signal.SIGSTOP)
        time.sleep(3.0)
        os.kill(proc.pid, signal.SIGCONT)
        rc = proc.wait(120)
        logs = [p.read_text() for p in (out / "logs").glob("vehicle-*.log")]
        assert len(logs) == 4 and not any("leaving" in text for text in logs), logs
        sc = json.loads((out / "score.json").read_text())
        assert sc["metrics"]["vehicles_lost"] == 0, proc.stderr.read()
        assert sc["transport"]["vehicles_crashed"] == [] and rc in (0, 1)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)
