"""One-way Zenoh latency through the embedded router, scheduler-slice variants side by side.

Each variant is a router process, a sender and a receiver (three processes, as a vehicle ->
launcher's router -> vehicle); all variants run *at the same time*, so they see the same
load.  The sender puts a 200-byte message every 10 ms stamped with ``CLOCK_MONOTONIC``; the
receiver's pump thread (``ZenohBus.listen``) records now minus the stamp.  Variants differ by
``REFSWARM_LINK_SLICE_US`` (the slice of the threads carrying messages:
``refswarm.comms.thread_slice``; 0 = the kernel's default).

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 nice -n 10 python benchmarks/link_latency.py [--rounds 4] \
        [--slices 0,100,500] [--messages 1000]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

RECEIVER = """
import struct, sys, threading, time
import numpy as np
from refswarm.comms.zenoh_session import ZenohBus
lat, done = [], threading.Event()
with ZenohBus("lat", connect=[sys.argv[1]]) as b:
    def on_sample(s):
        p = s.payload.to_bytes()
        if p == b"end":
            done.set()
        else:
            lat.append(time.monotonic() - struct.unpack("<d", p[:8])[0])
    b.listen(b.key("team/**"), on_sample)
    b.put("ready", b"")
    done.wait(600)
np.save(sys.argv[2], np.array(lat))
"""

SENDER = """
import struct, sys, time
from refswarm.comms.zenoh_session import ZenohBus
with ZenohBus("lat", connect=[sys.argv[1]]) as b:
    time.sleep(1.0)
    t0 = time.monotonic()
    for i in range(int(sys.argv[2])):
        while time.monotonic() < t0 + 0.01 * i:
            time.sleep(0.002)
        b.put("team/1", struct.pack("<d", time.monotonic()) + bytes(200))
    time.sleep(0.5)
    b.put("team/1", b"end")
    time.sleep(0.5)
"""

VARIANT = """
import subprocess, sys
from refswarm.comms.zenoh_session import EmbeddedRouter, ZenohBus
receiver, sender, out, n = sys.argv[1:5]
with EmbeddedRouter() as r, ZenohBus("lat", connect=[r.endpoint]) as b:
    ready = b.subscribe("ready")
    rx = subprocess.Popen([sys.executable, "-c", receiver, r.endpoint, out])
    assert ready.wait(300), "receiver not ready"
    subprocess.run([sys.executable, "-c", sender, r.endpoint, n], timeout=900)
    rx.wait(300)
"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--slices", default="0,100,500", help="slices in us (0 = default)")
    ap.add_argument("--messages", type=int, default=1000)
    a = ap.parse_args()
    slices = [int(s) for s in a.slices.split(",")]
    tmp = Path(tempfile.mkdtemp(prefix="refswarm-lat-"))
    env0 = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    print(f"{a.messages} messages at 100 Hz per variant, variants at the same time; ms")
    pooled: dict[int, list] = {s: [] for s in slices}
    for rnd in range(a.rounds):
        load0 = os.getloadavg()[0]
        procs = []
        for s in slices:
            out = tmp / f"slice-{s}.npy"
            env = dict(env0, REFSWARM_LINK_SLICE_US=str(s))
            cmd = [sys.executable, "-c", VARIANT, RECEIVER, SENDER, str(out), str(a.messages)]
            procs.append(subprocess.Popen(cmd, env=env))
        for p in procs:
            p.wait()
        load = 0.5 * (load0 + os.getloadavg()[0])
        cells = []
        for s in slices:
            x = np.load(tmp / f"slice-{s}.npy") * 1e3
            pooled[s].append(x)
            cells.append(
                f"slice {s:3d} us: p50 {np.percentile(x, 50):6.2f} p99 {np.percentile(x, 99):8.2f}"
                f" >5 ms {100 * np.mean(x > 5):4.1f} %"
            )
        print(f"round {rnd} (load {load:5.1f}): " + " | ".join(cells), flush=True)
    print("all rounds:")
    for s, xs in pooled.items():
        x = np.concatenate(xs)
        p99s = [np.percentile(r, 99) for r in xs]
        print(
            f"  slice {s:3d} us: n {len(x)}  p50 {np.percentile(x, 50):6.2f}  p90"
            f" {np.percentile(x, 90):7.2f}  p99 {np.percentile(x, 99):8.2f}  >5 ms"
            f" {100 * np.mean(x > 5):4.1f} %  median of the rounds' p99 {np.median(p99s):7.2f}"
        )


if __name__ == "__main__":
    main()
