"""The threads that carry messages ask the scheduler for a short slice (comms/thread_slice.py):
Zenoh's runtime threads and the pump threads of a session, never the thread that computes."""

import json
import os
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from refswarm.comms.thread_slice import (
    DEFAULT_SLICE_US,
    SLICE_ENV,
    ZENOH_THREAD_PREFIXES,
    custom_slices_supported,
    get_slice_ns,
)
from refswarm.comms.zenoh_session import EmbeddedRouter, ZenohBus

SHORT_NS = DEFAULT_SLICE_US * 1000


pytestmark = pytest.mark.skipif(
    not custom_slices_supported(), reason="needs Linux 6.12+ (EEVDF custom slices)"
)


def _threads() -> dict[int, tuple[str, int | None]]:
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/comm") as f:
                out[int(tid)] = (f.read().strip(), get_slice_ns(int(tid)))
        except OSError:
            continue
    return out


def test_zenoh_and_pump_threads_get_the_short_slice_and_the_calling_thread_keeps_its_own(
    monkeypatch,
):
    """After a router and a session of a real-time run are open and a sample went through
    them, every Zenoh runtime thread of the process and the pump that handed the sample over
    run with the short slice; the thread that opened them (a vehicle's or the launcher's
    computing thread) has its own slice back."""
    monkeypatch.delenv(SLICE_ENV, raising=False)
    me = threading.get_native_id()
    mine = get_slice_ns(me)
    assert mine != SHORT_NS
    pumped = []
    with (
        EmbeddedRouter(short_slices=True) as router,
        ZenohBus("t-slice", connect=[router.endpoint], short_slices=True) as bus,
    ):
        bus.listen(
            bus.key("team/**"),
            lambda s: pumped.append(get_slice_ns(threading.get_native_id())),
        )
        time.sleep(0.3)
        bus.put("team/1", b"x")
        end = time.monotonic() + 10.0
        while not pumped and time.monotonic() < end:
            time.sleep(0.01)
        zenoh_threads = {
            t: s for t, (name, s) in _threads().items() if name.startswith(ZENOH_THREAD_PREFIXES)
        }
        assert pumped == [SHORT_NS]
        assert len(zenoh_threads) >= 4
        assert set(zenoh_threads.values()) == {SHORT_NS}, zenoh_threads
        assert get_slice_ns(me) == mine


CHILD = textwrap.dedent(
    """
    import json, os, sys
    from refswarm.comms.thread_slice import get_slice_ns
    from refswarm.comms.zenoh_session import EmbeddedRouter, ZenohBus
    short = sys.argv[1] == "1"
    with (
        EmbeddedRouter(short_slices=short) as r,
        ZenohBus("t", connect=[r.endpoint], short_slices=short) as b,
    ):
        b.subscribe("x")
        b.put("x", b"1")
        print(json.dumps([get_slice_ns(int(t)) for t in os.listdir("/proc/self/task")]))
    """
)


@pytest.mark.parametrize("short, env", [("0", {}), ("1", {SLICE_ENV: "0"})])
def test_lockstep_sessions_and_slice_zero_leave_every_thread_at_the_kernels_default(short, env):
    """Sessions of a lockstep run (``short_slices=False``), or ``REFSWARM_LINK_SLICE_US=0``:
    no thread of the process asks for a slice."""
    out = subprocess.run(
        [sys.executable, "-c", CHILD, short],
        env=dict(os.environ, **env),
        capture_output=True,
        text=True,
        timeout=120,
    )
    slices = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(slices) >= 5 and SHORT_NS not in slices
