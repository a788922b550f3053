"""A foreign Zenoh session attacks a running team's control plane (real sessions and
processes, no mocks).

Without Zenoh access control (the team on a router the test owns, as with ``--zenoh-connect``)
the outsider sends, on every channel (team, clock, beat, ack, truth, liveliness), random
bytes, wrong-key messages, a replay of a captured authenticated message and a flood: the run
completes with the clean run's results, and every rejection is counted on its channel.  It
also declares the liveliness tokens of a vehicle and of the launcher: a frozen vehicle is
still found, and a killed launcher leaves no vehicle behind.  With the embedded router's
access control on, the outsider is refused at the router.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import zenoh  # noqa: E402,F401  (a hard dependency: a broken install fails, never skips)
from hypothesis import given, settings
from hypothesis import strategies as st

from refswarm.comms.zenoh_security import credentials  # noqa: E402
from refswarm.comms.zenoh_session import EmbeddedRouter, ZenohBus  # noqa: E402
from refswarm.comms.zenoh_transport import FRAME_BYTES, make_frame  # noqa: E402
from refswarm.missions.build import Overrides  # noqa: E402
from refswarm.missions.loader import dump_yaml  # noqa: E402
from refswarm.missions.rundir import LIBRARY  # noqa: E402
from refswarm.missions.wire import ControlReceiver, ControlSender, pack, wire_key  # noqa: E402
from tests.missions.zenoh_helpers import (  # noqa: E402
    REJECTED,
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

FLOOD = 300
CONTROL = ("clock", "beat", "ack/1", "truth/1")


class Outsider:
    """A Zenoh session without the team key that records what it can and attacks."""

    def __init__(self, run_id: str, endpoint: str) -> None:
        self.bus = ZenohBus(run_id, connect=[endpoint])
        self.captured: dict[str, tuple[bytes, bytes | None]] = {}
        for suffix in ("clock", "beat", "ack/*", "truth/*", "team/**"):
            self.bus.session.declare_subscriber(self.bus.key(suffix), self._keep)

    def _keep(self, sample) -> None:
        key = str(sample.key_expr).split("/", 2)[2]
        att = sample.attachment
        self.captured.setdefault(
            key, (sample.payload.to_bytes(), None if att is None else att.to_bytes())
        )

    def attack_control(self, suffix: str) -> None:
        """Random bytes (long: bad tag; short: malformed), a wrong-key message, a replay
        of the first authenticated message captured on ``suffix``, a flood of random bytes."""
        b = self.bus
        b.put(suffix, os.urandom(64))
        b.put(suffix, b"\x01\x02")
        wrong = pack(wire_key(b"w" * 32), {"type": "tick", "to": 10**6, "run": "x", "n": 10**9})
        b.put(suffix, wrong)
        b.put(suffix, self.captured[suffix][0])
        for _ in range(FLOOD):
            b.put(suffix, os.urandom(48))

    def attack_team(self) -> None:
        b = self.bus
        key, (payload, att) = next((k, v) for k, v in self.captured.items() if k[:5] == "team/")
        b.put(key, payload, attachment=att)  # replay
        b.put("team/1", b"\x44\x00garbage")  # no frame: malformed
        fake = os.urandom(20)
        b.put("team/1", fake, attachment=make_frame(b"y" * 32, 1, 10**6, 1, fake))  # wrong key
        for _ in range(FLOOD):
            b.put("team/2", os.urandom(20), attachment=os.urandom(FRAME_BYTES))

    def close(self) -> None:
        self.bus.close()


def test_a_foreign_session_on_every_channel_changes_nothing_and_is_counted(tmp_path):
    """Replaying ONE captured clock message killed every vehicle on the old code; forged
    clock/ack/truth were counted nowhere.  Now: same results as the clean run, and per
    channel exactly the rejections sent (each vehicle counts each clock/beat/team copy)."""
    ov = Overrides(duration_s=8.0)
    state: dict = {}

    def on_started(team):
        state["out"] = Outsider(state["run_id"], state["endpoint"])
        tokens = state["out"].bus
        for name in ("3", "launcher", "99", *(f"x{i}" for i in range(20))):
            tokens.declare_alive(name)

    def progress(k, n, wall, info):
        out = state["out"]
        if k >= 300 and "attacked" not in state and "team/" in str(list(out.captured)):
            # a fast run can reach tick 300 before the first beat (every 0.25 s) was heard
            wait_until(lambda: all(c in out.captured for c in CONTROL), 2.0)
            state["attacked"] = k
            for suffix in CONTROL:
                if suffix in out.captured:  # (the old launcher sent no beat)
                    out.attack_control(suffix)
            out.attack_team()

    with EmbeddedRouter() as router:
        state["endpoint"] = router.endpoint
        state["run_id"] = unique_run_id("attacked")
        try:
            sc, log, _, fig = run_zenoh(
                "target-detection",
                ov,
                progress=progress,
                on_started=on_started,
                tmp=tmp_path,
                connect=router.endpoint,
                run_id=state["run_id"],
            )
        finally:
            if "out" in state:
                state["out"].close()
    assert "attacked" in state
    m = sc["metrics"]
    assert fig["vehicles_crashed"] == [] and m["vehicles_lost"] == 0
    ref, ref_log, _ = inproc("target-detection", ov)
    assert strip(sc, *REJECTED) == strip(ref, *REJECTED)
    assert log == ref_log
    rej = fig["control_rejections"]
    per_copy = {"rejected_forged": 2 + FLOOD, "rejected_malformed": 1, "rejected_replayed": 1}
    for ch in ("clock", "beat"):  # four vehicles receive each copy
        assert rej[ch] == {k: 4 * v for k, v in per_copy.items()}, ch
    for ch in ("ack", "truth"):  # the launcher alone
        assert rej[ch] == per_copy, ch
    assert rej["alive"]["rejected_forged"] == 21  # alive/99 and alive/x0..x19
    assert m["rejected_malformed"] == 4
    assert m["rejected_forged"] == 4 * (1 + FLOOD)
    assert m["rejected_replayed"] == 3  # the replayed sample's own sender skips it


def test_a_forged_alive_token_does_not_hide_a_frozen_vehicle(tmp_path):
    """An outsider holds ``alive/3``; vehicle 3 is frozen (SIGSTOP) at t = 4 s, with both
    cores busy.  The old launcher waited for the token to go and gave up after 30 s with no
    score.json; now vehicle 3 misses the adaptive deadline and the run completes."""
    state: dict = {}

    def on_started(team):
        state["team"] = team
        state["out"] = Outsider(state["run_id"], state["endpoint"])
        state["out"].bus.declare_alive("3")

    def progress(k, n, wall, info):
        if k >= 400 and "stopped" not in state:
            os.kill(state["team"].procs[3].pid, signal.SIGSTOP)
            state["stopped"] = time.monotonic()

    with cpu_hog(), EmbeddedRouter() as router:
        state["endpoint"] = router.endpoint
        state["run_id"] = unique_run_id("frozen")
        try:
            t = time.monotonic()
            sc, log, res, fig = run_zenoh(
                "target-detection",
                Overrides(duration_s=8.0),
                progress=progress,
                on_started=on_started,
                tmp=tmp_path,
                connect=router.endpoint,
                run_id=state["run_id"],
            )
        finally:
            if "out" in state:
                state["out"].close()
    assert time.monotonic() - t < 60
    assert fig["vehicles_crashed"] == [3] and sc["metrics"]["vehicles_lost"] == 1
    assert fig["lost_because"]["3"].startswith("no answer")
    lost = [d for d in log["decisions"] if d["task"] == 4]
    assert len(lost) == 1 and lost[0]["vehicles"] == [3]
    assert res.recorder.alive[-1].tolist() == [True, True, False, True]


def _launch_orphan_test(tmp_path, run_id, endpoint, env, by_hand, mission=None):
    mission = str(mission or LIBRARY / "target-detection.yaml")
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "refswarm", "run", mission, "--quiet", "--out", str(out)]
    cmd += ["--zenoh-connect", endpoint, "--run-id", run_id]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    log = open(tmp_path / "launcher.log", "w")  # noqa: SIM115 - the process holds it
    launcher = subprocess.Popen(
        cmd + (["--external", "4"] if by_hand else []),
        env=env,
        start_new_session=True,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    log.close()
    hand = None
    if by_hand:
        hand = subprocess.Popen(
            [sys.executable, "-m", "refswarm", "vehicle", mission, "--id", "4"]
            + ["--connect", endpoint, "--run-id", run_id],
            env=env,
            start_new_session=True,
            **quiet,
        )
    return launcher, hand, out / "logs" / "team.json"


def _gone_after_kill(launcher, pids: list[int]) -> tuple[float, list[int]]:
    """SIGKILL the launcher; seconds until none of ``pids`` is alive, and who was left."""
    os.kill(launcher.pid, signal.SIGKILL)
    t = time.monotonic()
    launcher.wait(5)
    wait_until(lambda: not any(alive(p) for p in pids), 20)
    return time.monotonic() - t, [p for p in pids if alive(p)]


def _end(run_id: str, *procs) -> None:
    for p in procs:
        if p is not None and p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    for pid in vehicle_processes(run_id):
        os.kill(pid, signal.SIGKILL)


def test_a_killed_launcher_leaves_no_vehicle_whatever_an_outsider_declares(tmp_path):
    """An outsider holds ``alive/launcher``; the launcher (its own process, vehicles 1-3
    its children, vehicle 4 started by hand as on another machine) is SIGKILLed once the
    team runs.  The old vehicles waited for the token to go: all orphaned.  Now the
    children die with their parent (PR_SET_PDEATHSIG) and vehicle 4 when the launcher's
    authenticated beat stops (2 s, confirmed by 0.5 s more): every one within 3 s, with a
    CPU hog on both cores (measured 2.3-2.6 s)."""
    key = bytes(range(32))
    run_id = unique_run_id("orphans")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", REFSWARM_KEY=key.hex())
    rx = ControlReceiver(wire_key(key), run_id)
    ran: list[int] = []

    def team_runs() -> bool:  # vehicle 4 has acknowledged a batch: it hears the launcher
        for item in acks.drain():
            msg = rx.accept("ack", item.key, item.payload, sender=4)
            if msg is not None and msg[0]["type"] == "ack":
                ran.append(msg[0]["tick"])
        return bool(ran)

    with EmbeddedRouter() as router:
        outsider = ZenohBus(run_id, connect=[router.endpoint])
        outsider.declare_alive("launcher")
        acks = outsider.subscribe("ack/4")
        launcher, by_hand, team = _launch_orphan_test(
            tmp_path, run_id, router.endpoint, env, by_hand=True
        )
        try:
            assert wait_until(team_runs, 180)
            pids = [*json.loads(team.read_text())["pids"].values(), by_hand.pid]
            assert all(alive(p) for p in pids)
            with cpu_hog():
                took, left = _gone_after_kill(launcher, pids)
            print(f"after the launcher's SIGKILL every vehicle was gone in {took:.2f} s")
            assert not left and took < 3.0, (took, left, by_hand.poll())
            assert by_hand.wait(1) == 1  # it left because the launcher fell silent
        finally:
            _end(run_id, launcher, by_hand)
            outsider.close()


def test_a_launcher_killed_while_its_vehicles_start_takes_them_at_once(tmp_path):
    """A 12-vehicle launcher is SIGKILLed while it is still starting its vehicles (3 of
    them exist), with a CPU hog on both cores.  The old vehicles armed the parent-death
    signal only after their imports and then, flagged, finished building, opened the
    session and only then left: 5.3-8.4 s under a hog (the cause of the killed-launcher test
    above failing under the full suite).  Now the launcher arms it in each child before
    exec and SIGTERM keeps its default action until the vehicle runs: every vehicle of the
    run is gone within the issue's 3 s (measured 0.07-0.13 s)."""
    from tests.missions.test_scale import ideal_team

    run_id = unique_run_id("starting")
    mission = tmp_path / "team-12.yaml"
    mission.write_text(dump_yaml(ideal_team(12, 3.0)))
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    with EmbeddedRouter() as router, cpu_hog(4):
        launcher, _, team = _launch_orphan_test(
            tmp_path, run_id, router.endpoint, env, by_hand=False, mission=mission
        )
        try:
            started = wait_until(lambda: len(launched_vehicles(launcher.pid)) >= 3, 180, 0.002)
            assert started, (tmp_path / "launcher.log").read_text()[-2000:]
            pids = launched_vehicles(launcher.pid)
            took, left = _gone_after_kill(launcher, pids)
            print(f"{len(pids)} vehicles still starting were gone {took:.2f} s after the SIGKILL")
            assert not left and took < 3.0, (took, left)
            assert vehicle_processes(run_id) == []  # nor any the launcher forked meanwhile
            assert not team.exists()  # the team had not joined
        finally:
            _end(run_id, launcher)


def test_with_access_control_an_outsider_is_refused_and_a_vehicle_keeps_to_its_keys(tmp_path):
    """The embedded router (the default) requires the run's credentials: a session without
    them, or with a wrong password, is refused at the router; an authenticated vehicle may
    not read ground truth, publish another vehicle's ack or the clock (the launcher and the
    other vehicles never see those puts).  The old router let anyone read 318 kB of
    ground truth in 2 s."""
    key = bytes(range(32))
    ov = Overrides(duration_s=6.0)
    state: dict = {"truth": 0, "clock": 0}

    def on_started(team):
        info = json.loads((tmp_path / "team.json").read_text())
        ep, run_id = info["router"], info["run_id"]
        with pytest.raises(Exception, match="Unable to connect"):  # no credentials
            ZenohBus(run_id, connect=[ep]).close()
        with pytest.raises(Exception, match="Unable to connect"):  # a wrong password
            wrong = credentials(b"z" * 32, run_id, "launcher")
            ZenohBus(run_id, connect=[ep], credentials=wrong).close()
        state["v1"] = v1 = ZenohBus(run_id, connect=[ep], credentials=credentials(key, run_id, 1))
        v1.session.declare_subscriber(v1.key("truth/*"), lambda s: state.__setitem__("truth", 1))
        v1.session.declare_subscriber(v1.key("clock"), lambda s: state.__setitem__("clock", 1))
        state["v2"] = ZenohBus(run_id, connect=[ep], credentials=credentials(key, run_id, 2))

    def progress(k, n, wall, info):
        v2 = state["v2"]  # a second session: the listener does not hear its own puts
        if k >= 200 and "sent" not in state:
            state["sent"] = k
            v2.put("ack/3", os.urandom(64))
            v2.put("truth/3", os.urandom(64))
            v2.put("clock", os.urandom(64))

    try:
        sc, log, _, fig = run_zenoh(
            "target-detection", ov, progress=progress, on_started=on_started, tmp=tmp_path, key=key
        )
    finally:
        for name in ("v1", "v2"):
            if name in state:
                state[name].close()
    assert state["clock"] == 1 and state["truth"] == 0  # it hears the clock, not the truth
    rej = fig["control_rejections"]
    assert all(rej[ch] == dict.fromkeys(REJECTED, 0) for ch in ("clock", "ack", "truth"))
    ref = inproc("target-detection", ov)[0]
    assert strip(sc) == strip(ref)


# ---------------------------------------------------------------------- the receiver alone

WKEY = wire_key(b"k" * 32)


def _receiver():
    return ControlReceiver(WKEY, "run-a")


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=200))
def test_no_bytes_make_the_receiver_raise_and_each_is_counted(data):
    r = _receiver()
    assert r.accept("clock", "refswarm/run-a/clock", data) is None
    c = r.counters("clock")
    assert c.rejected_forged + c.rejected_malformed == 1


@settings(max_examples=100, deadline=None)
@given(st.dictionaries(st.text(max_size=5), st.integers() | st.text(max_size=5), max_size=4))
def test_authentic_headers_of_any_shape_never_raise(header):
    r = _receiver()
    data = pack(WKEY, header)
    out = r.accept("ack", "refswarm/run-a/ack/1", data, sender=1)
    assert out is None  # no run binding, no number, no id: rejected, counted
    assert sum(r.counters("ack").as_dict().values()) == 1


def test_only_strictly_newer_messages_of_the_run_and_sender_are_taken():
    tx = ControlSender(WKEY, "run-a")
    first, second = tx.pack({"type": "tick", "id": 1}), tx.pack({"type": "tick", "id": 1})
    r = _receiver()
    key = "refswarm/run-a/ack/1"
    assert r.accept("ack", key, second, sender=1)[0]["n"] == 2
    assert r.accept("ack", key, first, sender=1) is None  # older
    assert r.accept("ack", key, second, sender=1) is None  # the same again
    assert r.accept("ack", "refswarm/run-a/ack/2", second, sender=2) is None  # not vehicle 2's
    other = ControlSender(WKEY, "run-b").pack({"type": "tick", "id": 1})
    assert r.accept("ack", key, other, sender=1) is None  # another run, same key
    assert r.counters("ack").as_dict() == {
        "rejected_malformed": 0,
        "rejected_forged": 2,
        "rejected_replayed": 2,
    }
