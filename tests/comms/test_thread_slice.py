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
    get_slice_ns,
    set_slice_ns,
)
from refswarm.comms.zenoh_session import EmbeddedRouter, ZenohBus

SHORT_NS = DEFAULT_SLICE_US * 1000


def _kernel_takes_custom_slices() -> bool:
    seen = []

    def probe() -> None:
        tid = threading.get_native_id()
        seen.append(set_slice_ns(tid, SHORT_NS) and get_slice_ns(tid) == SHORT_NS)

    t = threading.Thread(target=probe)
    t.start()
    t.join()
    return bool(seen and seen[0])


pytestmark = pytest.mark.skipif(
    not _kernel_takes_custom_slices(), reason="needs Linux 6.12+ (EEVDF custom slices)"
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
    """After a router and a session are open and a sample went through them, every Zenoh
    runtime thread of the process and the pump that handed the sample over run with the
    short slice; the thread that opened them (a vehicle's or the launcher's computing
    thread) has its own slice back."""
    monkeypatch.delenv(SLICE_ENV, raising=False)
    me = threading.get_native_id()
    mine = get_slice_ns(me)
    assert mine != SHORT_NS
    pumped = []
    with EmbeddedRouter() as router, ZenohBus("t-slice", connect=[router.endpoint]) as bus:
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
    import json, os
    from refswarm.comms.thread_slice import get_slice_ns
    from refswarm.comms.zenoh_session import EmbeddedRouter, ZenohBus
    with EmbeddedRouter() as r, ZenohBus("t", connect=[r.endpoint]) as b:
        b.subscribe("x")
        b.put("x", b"1")
        print(json.dumps([get_slice_ns(int(t)) for t in os.listdir("/proc/self/task")]))
    """
)


def test_slice_zero_leaves_every_thread_at_the_kernels_default():
    env = dict(os.environ, **{SLICE_ENV: "0"})
    out = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=120
    )
    slices = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(slices) >= 5 and SHORT_NS not in slices
