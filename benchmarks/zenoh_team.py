"""Teams over Zenoh (one process per vehicle) next to the in-process transport, in one run.

Prints:

1. the per-message Zenoh overhead on the wire: bytes a publishing session sends through a
   counting TCP proxy on loopback per ``put`` (express, reliable) minus the bytes refswarm
   handed over (message + frame), idle keep-alive traffic subtracted;
2. wall time and real-time factor (simulated / wall, clock loop only, and including process
   start-up) of ``target-detection`` (4 ideal vehicles) and of generated 16- and 32-vehicle
   point-mass teams, lockstep over Zenoh and in-process;
3. decision delivery latency p50 / p99 (sender's ``put`` to the receiver's callback,
   CLOCK_MONOTONIC, loopback, no impairment) in real-time mode, on a generated 4-vehicle
   mission that issues a decision every 0.25 s.

Run: ``OPENBLAS_NUM_THREADS=1 python benchmarks/zenoh_team.py [--quick]``.
Goals (issue 5): 4 vehicles >= 20x real time in lockstep; 32 point-mass >= 1x; p99 < 5 ms.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from refswarm.missions.build import Overrides  # noqa: E402
from refswarm.missions.launcher import LaunchOptions, run_processes  # noqa: E402
from refswarm.missions.rundir import LIBRARY  # noqa: E402


# ----------------------------------------------------------------------------- overhead
class CountingProxy:
    """TCP proxy 127.0.0.1:port -> target, counting bytes client->server."""

    def __init__(self, target_port: int) -> None:
        self.target = ("127.0.0.1", target_port)
        self.up = 0
        self.down = 0
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(4)
        self.port = self.sock.getsockname()[1]
        self._stop = False
        threading.Thread(target=self._accept, daemon=True).start()

    def _pipe(self, a, b, up: bool) -> None:
        try:
            while True:
                data = a.recv(65536)
                if not data:
                    break
                if up:
                    self.up += len(data)
                else:
                    self.down += len(data)
                b.sendall(data)
        except OSError:
            pass
        finally:
            for s in (a, b):
                try:
                    s.close()
                except OSError:
                    pass

    def _accept(self) -> None:
        while not self._stop:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            s = socket.create_connection(self.target)
            threading.Thread(target=self._pipe, args=(c, s, True), daemon=True).start()
            threading.Thread(target=self._pipe, args=(s, c, False), daemon=True).start()

    def close(self) -> None:
        self._stop = True
        self.sock.close()


def zenoh_overhead(n: int = 2000) -> dict:
    from refswarm.comms.zenoh_session import EmbeddedRouter, ZenohBus
    from refswarm.comms.zenoh_transport import FRAME_BYTES

    out = {}
    with EmbeddedRouter() as router:
        port = int(router.endpoint.rsplit(":", 1)[1])
        proxy = CountingProxy(port)
        with (
            ZenohBus("ovh", connect=[f"tcp/127.0.0.1:{proxy.port}"]) as pub,
            ZenohBus("ovh", connect=[router.endpoint]) as sub,
        ):
            box = sub.subscribe("team/**")
            pub.put("team/1", b"warm-up")
            time.sleep(0.5)
            box.drain()
            for size, att in ((40, FRAME_BYTES), (40, 0), (200, FRAME_BYTES)):
                payload = bytes(size)
                attachment = bytes(att) if att else None
                up0 = proxy.up
                t0 = time.monotonic()
                for _ in range(n):
                    pub.put("team/1", payload, attachment=attachment)
                    time.sleep(0.0005)  # one put per batch, as team traffic is
                while len(box._items) < n and time.monotonic() - t0 < 20:
                    time.sleep(0.01)
                el = time.monotonic() - t0
                sent = proxy.up - up0
                box.drain()
                # idle traffic (keep-alives) over the same time
                up1 = proxy.up
                time.sleep(min(el, 2.0))
                idle = (proxy.up - up1) * el / min(el, 2.0)
                per = (sent - idle) / n
                out[(size, att)] = (per, per - size - att)
        proxy.close()
    return out


# ----------------------------------------------------------------------------- missions
def generated_team(n: int, kind: str, duration: float, decision_every: float | None) -> dict:
    """A team of ``n`` on a line survey, a spacing change at 5 s (or one every ``decision_every``)."""
    side = int(np.ceil(np.sqrt(n)))
    vehicles = [{"id": i + 1} for i in range(n)]
    vehicles[0]["role"] = "master"
    rules = [{"at_s": 5.0, "task": 2, "lead_s": 0.5}]
    if decision_every:
        rules = [
            {"at_s": round(float(t), 4), "task": 2 + (j % 2), "lead_s": 0.1}
            for j, t in enumerate(np.arange(1.0, duration - 1.0, decision_every))
        ]
    return {
        "name": f"bench-{n}-{kind}",
        "duration_s": duration,
        "seed": 3,
        "team": {
            "kind": kind,
            "vehicles": vehicles,
            "initial": {"spread_radius": 1.2 * side, "min_spacing": 1.0},
        },
        "trajectories": {"line": {"type": "line", "origin": [0, 0], "velocity": [0.5, 0]}},
        "tasks": [
            {"number": 1, "name": "survey", "actions": [{"vehicles": "all", "trajectory": "line"}]},
            {
                "number": 2,
                "name": "wider",
                "actions": [{"beta": 2.0, "ramp_s": 1.0}],
                "once_per_ref": False,
            },
            {
                "number": 3,
                "name": "closer",
                "actions": [{"beta": 0.5, "ramp_s": 1.0}],
                "once_per_ref": False,
            },
        ],
        "rules": rules,
        "link": {"delay_s": 0.5},
    }


def inproc(path: Path) -> float:
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.runner import run

    mission, lines, _ = load(path)
    return run(build(mission, lines, str(path), Overrides())).wall_s


def zenoh(path: Path, realtime: bool = False) -> tuple[float, float, dict]:
    t = time.perf_counter()
    res, fig = run_processes(path, Overrides(), LaunchOptions(realtime=realtime))
    return res.wall_s, time.perf_counter() - t, fig


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the 32-vehicle team")
    ap.add_argument("--latency-only", action="store_true", help="only the real-time latency")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="refswarm-bench-"))
    if not a.latency_only:
        overhead()
        lockstep(tmp, a.quick)
    latency(tmp)


def overhead() -> None:
    print("== Zenoh overhead per put (express, reliable; TCP payload bytes on loopback)")
    for (size, att), (per, extra) in zenoh_overhead().items():
        print(
            f"  message {size:4d} B + frame {att:2d} B: {per:7.1f} B on the wire per message, "
            f"Zenoh overhead {extra:5.1f} B (+ TCP/IP headers, 52 B per segment on lo)"
        )


def lockstep(tmp: Path, quick: bool) -> None:
    cases = [("target-detection (4 ideal)", LIBRARY / "target-detection.yaml")]
    sizes = [16] if quick else [16, 32]
    for n in sizes:
        p = tmp / f"team-{n}.yaml"
        p.write_text(yaml.safe_dump(generated_team(n, "pointmass", 20.0, None)))
        cases.append((f"generated {n} point-mass", p))
    print("\n== lockstep, wall time and real-time factor (clock loop; with start-up)")
    from refswarm.missions.loader import load

    for label, path in cases:
        dur = load(path)[0].duration_s
        w_in = inproc(path)
        w_z, w_tot, fig = zenoh(path)
        print(
            f"  {label:28s} {dur:5.0f} s  inproc {w_in:6.2f} s (x{dur / w_in:5.1f})   "
            f"zenoh {w_z:6.2f} s (x{dur / w_z:5.1f}; with start-up {w_tot:5.1f} s, "
            f"x{dur / w_tot:4.1f})  batch {fig['batch_ticks']} ticks"
        )


RAW_CHILD = """
import struct, sys, threading, time
import numpy as np
from refswarm.comms.zenoh_session import ZenohBus
lat, done = [], threading.Event()
with ZenohBus("lat", connect=[sys.argv[1]]) as b:
    def cb(s):
        p = s.payload.to_bytes()
        if p == b"end":
            done.set()
        else:
            lat.append(time.monotonic() - struct.unpack("<d", p)[0])
    b.session.declare_subscriber(b.key("team/**"), cb)
    print("ready", flush=True)
    done.wait(60)
a = np.array(lat) * 1e3
print(len(a), np.percentile(a, 50), np.percentile(a, 99))
"""


def raw_latency(n: int = 500) -> tuple[int, float, float]:
    """One-way put -> callback latency between two otherwise idle processes (100 Hz)."""
    import struct
    import subprocess

    from refswarm.comms.zenoh_session import EmbeddedRouter, ZenohBus

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with EmbeddedRouter() as r, ZenohBus("lat", connect=[r.endpoint]) as b:
        child = subprocess.Popen(
            [sys.executable, "-c", RAW_CHILD, r.endpoint],
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        child.stdout.readline()
        time.sleep(0.5)
        for _ in range(n):
            b.put("team/1", struct.pack("<d", time.monotonic()))
            time.sleep(0.01)
        time.sleep(0.3)
        b.put("team/1", b"end")
        count, p50, p99 = child.communicate(timeout=30)[0].split()
    return int(count), float(p50), float(p99)


def latency(tmp: Path) -> None:
    print("\n== real time, decision delivery latency (loopback, no impairment)")
    count, p50, p99 = raw_latency()
    print(
        f"  raw Zenoh, two idle processes via the router, 100 Hz: {count} puts  "
        f"p50 {p50:.2f} ms  p99 {p99:.2f} ms"
    )
    p = tmp / "latency.yaml"
    p.write_text(yaml.safe_dump(generated_team(4, "ideal", 30.0, 0.25)))
    w_z, w_tot, fig = zenoh(p, realtime=True)
    for kind, st in fig["delivery_latency_s"].items():
        print(
            f"  kind {kind}: {st['count']:4d} deliveries  p50 {1e3 * st['p50']:.2f} ms  "
            f"p99 {1e3 * st['p99']:.2f} ms  max {1e3 * st['max']:.2f} ms"
        )
    print(f"  (30 s mission took {w_z:.2f} s of clock loop: x{30.0 / w_z:.2f} real time)")


if __name__ == "__main__":
    main()
