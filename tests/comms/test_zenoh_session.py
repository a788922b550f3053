"""Real Zenoh sessions on loopback: delivery through the embedded router, liveliness of a
killed process, clean exit of a process that opened a session."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
import zenoh  # noqa: F401  (a hard dependency: a broken install fails, never skips)

from refswarm.comms.zenoh_session import EmbeddedRouter, ZenohBus, session_config


def _wait_for(predicate, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def test_samples_reach_python_on_a_pump_thread_at_the_sessions_priority():
    """No Zenoh thread waits for the GIL: a sample is handed to Python by a pump thread of the
    session (not by Zenoh's own threads, which would stall routing through a busy launcher),
    and a subscription made by a thread that lowered its priority (a vehicle's computing
    thread) is still pumped at the priority the session was opened with."""
    import threading

    with EmbeddedRouter() as router, ZenohBus("t-pump", connect=[router.endpoint]) as bus:
        opened_at = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
        seen: list = []

        def on_sample(sample) -> None:
            me = threading.current_thread()
            seen.append((me.name, os.getpriority(os.PRIO_PROCESS, threading.get_native_id())))

        def computing_thread() -> None:
            tid = threading.get_native_id()
            os.setpriority(os.PRIO_PROCESS, tid, min(19, opened_at + 3))
            bus.listen(bus.key("team/**"), on_sample)

        worker = threading.Thread(target=computing_thread)
        worker.start()
        worker.join()
        time.sleep(0.2)
        bus.put("team/1", b"x")
        assert _wait_for(lambda: seen, 5.0)
        name, nice = seen[0]
        assert name.startswith("zenoh-pump"), name
        assert nice == opened_at


def test_messages_cross_the_embedded_router_in_order_with_attachments():
    with EmbeddedRouter() as router:
        with (
            ZenohBus("t1", connect=[router.endpoint]) as a,
            ZenohBus("t1", connect=[router.endpoint]) as b,
        ):
            inbox = b.subscribe("team/**")
            time.sleep(0.2)
            for i in range(200):
                a.put("team/1", i.to_bytes(4, "big"), attachment=b"\x07")
            assert _wait_for(lambda: len(inbox._items) >= 200, 5.0)
            got = inbox.drain()
            assert [int.from_bytes(r.payload, "big") for r in got] == list(range(200))
            assert all(r.key == "refswarm/t1/team/1" and r.attachment == b"\x07" for r in got)


def test_other_runs_are_not_heard():
    """Positive controls: run A's own subscriber hears the put (so it went through the router)
    before run B's publisher sends a control message; run B hears the control and only it."""
    with EmbeddedRouter() as router:
        with (
            ZenohBus("runA", connect=[router.endpoint]) as a,
            ZenohBus("runA", connect=[router.endpoint]) as a_peer,
            ZenohBus("runB", connect=[router.endpoint]) as b,
            ZenohBus("runB", connect=[router.endpoint]) as b_peer,
        ):
            inbox = b.subscribe("team/**")
            heard_a = a_peer.subscribe("team/**")
            time.sleep(0.2)
            a.put("team/1", b"x")
            assert _wait_for(lambda: len(heard_a._items) >= 1, 5.0)  # delivered within run A
            b_peer.put("team/2", b"control")
            assert _wait_for(lambda: len(inbox._items) >= 1, 5.0)  # run B's delivery works
            time.sleep(0.1)
            assert [r.payload for r in inbox.drain()] == [b"control"]
            assert [r.payload for r in heard_a.drain()] == [b"x"]


CHILD = textwrap.dedent(
    """
    import sys, time
    from refswarm.comms.zenoh_session import ZenohBus
    bus = ZenohBus("live", connect=[sys.argv[1]])
    bus.declare_alive("7")
    print("ready", flush=True)
    if sys.argv[2] == "exit":
        bus.close()
        sys.exit(0)
    time.sleep(60)
    """
)


def _child(endpoint, how):
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, endpoint, how], stdout=subprocess.PIPE, text=True
    )


def test_a_killed_process_is_seen_lost_within_one_second():
    events = []
    with EmbeddedRouter() as router, ZenohBus("live", connect=[router.endpoint]) as watcher:
        watcher.watch_alive(lambda name, alive: events.append((name, alive, time.monotonic())))
        proc = _child(router.endpoint, "sleep")
        try:
            assert proc.stdout.readline().strip() == "ready"
            assert _wait_for(lambda: ("7", True) in [(n, a) for n, a, _ in events], 5.0)
            killed = time.monotonic()
            proc.send_signal(signal.SIGKILL)
            assert _wait_for(lambda: any(not a for _, a, _ in events), 3.0)
            lost_at = next(t for n, a, t in events if not a)
            assert lost_at - killed < 1.0
        finally:
            proc.kill()
            proc.wait(5)


def test_a_process_that_closes_its_session_exits_promptly():
    with EmbeddedRouter() as router:
        proc = _child(router.endpoint, "exit")
        assert proc.stdout.readline().strip() == "ready"
        assert proc.wait(timeout=10) == 0


def test_config_is_explicit_and_validated():
    cfg = session_config("client", connect=["tcp/127.0.0.1:7447"])
    assert cfg["scouting"]["multicast"]["enabled"] is False
    assert cfg["connect"]["endpoints"] == ["tcp/127.0.0.1:7447"]
    with pytest.raises(ValueError, match="mode"):
        session_config("broker")


def test_the_router_refuses_sessions_without_the_runs_credentials_and_keeps_each_to_its_keys():
    """Zenoh's user/password authentication and access control (zenoh_security): no
    credential or a wrong one is refused at the router; vehicle 1 publishes only its own
    ack/truth/team keys and holds only its own token; only the launcher hears truth."""
    from refswarm.comms.zenoh_security import RouterSecurity, credentials

    key, run = b"k" * 32, "acl"
    sec = RouterSecurity(key, run, [1, 2])
    try:
        with EmbeddedRouter(security=sec) as router:
            ep = [router.endpoint]
            for cred in (None, credentials(b"x" * 32, run, 1), credentials(key, "other", 1)):
                with pytest.raises(Exception, match="Unable to connect"):
                    ZenohBus(run, connect=ep, credentials=cred).close()
            with (
                ZenohBus(run, connect=ep, credentials=credentials(key, run, "launcher")) as lau,
                ZenohBus(run, connect=ep, credentials=credentials(key, run, 1)) as v1,
                ZenohBus(run, connect=ep, credentials=credentials(key, run, 2)) as v2,
            ):
                acks, truth = lau.subscribe("ack/*"), lau.subscribe("truth/*")
                clock, team, spy = (
                    v2.subscribe("clock"),
                    v2.subscribe("team/**"),
                    v2.subscribe("truth/*"),
                )
                events = []
                lau.watch_alive(lambda name, alive: events.append(name))
                v1.declare_alive("1")
                v1.declare_alive("2")  # not its own: denied
                time.sleep(0.4)
                for suffix in ("ack/1", "ack/2", "truth/1", "clock", "team/1", "team/2"):
                    v1.put(suffix, suffix.encode())
                lau.put("clock", b"tick")
                assert _wait_for(lambda: len(clock._items) >= 1 and len(team._items) >= 1, 3.0)
                time.sleep(0.3)
                assert [r.payload for r in acks.drain()] == [b"ack/1"]
                assert [r.payload for r in truth.drain()] == [b"truth/1"]
                assert [r.payload for r in clock.drain()] == [b"tick"]
                assert [r.payload for r in team.drain()] == [b"team/1"]
                assert spy.drain() == []
                assert events == ["1"]
    finally:
        sec.close()
    assert not os.path.exists(sec.dictionary)


def test_mutual_tls_delivers_and_refuses_sessions_without_a_certificate(tmp_path, monkeypatch):
    from refswarm.comms.zenoh_security import (
        TLS_CA_ENV,
        TLS_CERT_ENV,
        TLS_KEY_ENV,
        tls_from_env,
    )
    from refswarm.comms.zenoh_session import free_tcp_endpoint
    from tests.comms.tls_helpers import make_certificates

    d = make_certificates(tmp_path)
    monkeypatch.setenv(TLS_CA_ENV, str(d / "ca.pem"))
    monkeypatch.setenv(TLS_CERT_ENV, str(d / "router.pem"))
    monkeypatch.setenv(TLS_KEY_ENV, str(d / "router.key"))
    ep = "tls/" + free_tcp_endpoint().split("/", 1)[1]
    with EmbeddedRouter(ep, tls=tls_from_env(listening=True)) as router:
        monkeypatch.setenv(TLS_CERT_ENV, str(d / "vehicle.pem"))
        monkeypatch.setenv(TLS_KEY_ENV, str(d / "vehicle.key"))
        tls = tls_from_env(listening=False)
        assert tls["enable_mtls"] is True
        with (
            ZenohBus("t", connect=[router.endpoint], tls=tls) as a,
            ZenohBus("t", connect=[router.endpoint], tls=tls) as b,
        ):
            box = b.subscribe("x")
            time.sleep(0.3)
            a.put("x", b"over tls")
            assert _wait_for(lambda: len(box._items) == 1, 3.0)
        for bad in ({"root_ca_certificate": str(d / "ca.pem")}, None):  # no client certificate
            with pytest.raises(Exception, match="Unable to connect"):
                ZenohBus("t", connect=[router.endpoint], tls=bad).close()
        with pytest.raises(Exception, match="Unable to connect"):  # plain TCP to a TLS port
            ZenohBus("t", connect=[router.endpoint.replace("tls/", "tcp/")]).close()
