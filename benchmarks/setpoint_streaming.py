"""Benchmark: the setpoint streamer driving 16 MAVLink vehicles at 50 Hz (issue 6, item 8).

Two processes on loopback:

- the *vehicles*: 16 :class:`refswarm.comms.mavlink.VehicleEndpoint` (the real endpoint code, system ids
  1..16, each on its own UDP port) serviced every 5 ms as a vehicle loop would, with a fixed
  hovering state; each records the kernel arrival time (``SO_TIMESTAMP``) of every accepted
  setpoint;
- the *streamer*: one :class:`refswarm.comms.setpoint_streamer.SetpointStreamer` with 16 links
  (``udpout``), the PX4 activation sequence included (stream > 1 s, DO_SET_MODE OFFBOARD, arm,
  checked ACKs), at the requested rate.

Printed per vehicle: setpoints received, achieved rate (messages - 1 over the time from the
first to the last), inter-message jitter ``|dt - 1/rate|`` p50/p99/max, and whether the
vehicle ended in OFFBOARD and armed; overall: the worst rate error, the worst p99, and the CPU
share (process CPU time / wall time) of the streamer and of the vehicles' process.
Goal: every vehicle within 1 % of the rate, p99 jitter below 5 ms.  The vehicles' process
runs 3 s longer than the stream, so each vehicle's modes end with the offboard-loss hold.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 python benchmarks/setpoint_streaming.py            # 16 x 50 Hz x 60 s
    OPENBLAS_NUM_THREADS=1 python benchmarks/setpoint_streaming.py --duration 10
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from refswarm.comms.mavlink.endpoint import (  # noqa: E402
    EndpointConfig,
    Target,
    VehicleEndpoint,
    VehicleState,
)
from refswarm.comms.setpoint_streamer import SetpointLink, SetpointStreamer  # noqa: E402


def vehicles(n: int, seconds: float) -> None:
    """The vehicles' process: print the bound ports, service, then print the arrivals."""
    eps = [
        VehicleEndpoint(
            EndpointConfig(
                system_id=i, bind=("127.0.0.1", 0), destinations=(), record_arrivals=True
            )
        )  # fmt: skip
        for i in range(1, n + 1)
    ]
    print(json.dumps([ep.address[1] for ep in eps]), flush=True)
    cpu0, wall0 = time.process_time(), time.monotonic()
    t0 = time.monotonic()
    k = 0
    while time.monotonic() - t0 < seconds:
        now = time.monotonic()
        for i, ep in enumerate(eps):
            st = VehicleState(now - t0, (0.0, 2.0 * i, -10.0), (0.0, 0.0, 0.0))
            ep.service(now, st, Target((0.0, 2.0 * i, -10.0)))
        k += 1
        time.sleep(max(0.0, t0 + k * 0.005 - time.monotonic()))
    cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
    out = {
        "cpu_share": cpu,
        "vehicles": [
            {"id": ep.sid, "arrivals": ep.arrivals, "mode": ep.mode, "armed": ep.armed,
             "modes": "->".join(m for _, m in ep.mode_log),
             "rejected": ep.stats["rejected"], "bad": ep.stats["bad"]}
            for ep in eps
        ],
    }  # fmt: skip
    for ep in eps:
        ep.close()
    print(json.dumps(out), flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=16)
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--duration", type=float, default=60.0, help="streaming time [s]")
    ap.add_argument("--_vehicles", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args._vehicles is not None:
        vehicles(args.vehicles, args._vehicles)
        return 0
    proc = subprocess.Popen(
        [sys.executable, __file__, "--vehicles", str(args.vehicles),
         "--_vehicles", str(args.duration + 3.0)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        ports = json.loads(proc.stdout.readline())
        links = [
            SetpointLink(f"udpout:127.0.0.1:{port}", i + 1,
                         lambda t, i=i: Target((0.5 * t / 60.0, 2.0 * i, -10.0)))
            for i, port in enumerate(ports)
        ]  # fmt: skip
        streamer = SetpointStreamer(links, rate_hz=args.rate)
        cpu0, wall0 = time.process_time(), time.monotonic()
        report = streamer.run(args.duration)
        cpu_streamer = (time.process_time() - cpu0) / (time.monotonic() - wall0)
        streamer.close()
        result = json.loads(proc.stdout.readline())
    finally:
        if proc.poll() is None:
            proc.wait(timeout=args.duration + 30)
    period = 1.0 / args.rate
    print(f"{args.vehicles} vehicles x {args.rate:g} Hz x {args.duration:g} s on loopback")
    print(" id  received  rate [Hz]  err [%]  jitter p50 / p99 / max [ms]  armed  modes")
    worst_err, worst_p99 = 0.0, 0.0
    for v, link in zip(result["vehicles"], report.links, strict=True):
        t = np.array(v["arrivals"])
        dt = np.diff(t)
        rate = (len(t) - 1) / (t[-1] - t[0])
        err = 100.0 * (rate - args.rate) / args.rate
        jit = np.abs(dt - period) * 1e3
        p50, p99, mx = np.percentile(jit, 50), np.percentile(jit, 99), jit.max()
        worst_err = max(worst_err, abs(err))
        worst_p99 = max(worst_p99, p99)
        print(
            f"{v['id']:3d}  {len(t):8d}  {rate:9.3f}  {err:+7.3f}  "
            f"{p50:8.3f} / {p99:6.3f} / {mx:6.3f}        {v['armed']!s:5s}  {v['modes']}"
            + ("" if link.phase == "active" else f"  (streamer: {link.phase} {link.failure})")
        )
    print(f"worst rate error {worst_err:.3f} % (goal < 1 %), worst p99 jitter {worst_p99:.3f} ms "
          f"(goal < 5 ms)")  # fmt: skip
    print(f"CPU share: streamer {100 * cpu_streamer:.1f} % of one core, vehicles' process "
          f"{100 * result['cpu_share']:.1f} % (16 endpoints serviced at 200 Hz)")  # fmt: skip
    print(f"streamer ticks {report.ticks}, tick rate {report.rate_hz:.3f} Hz, "
          f"worst tick lateness {1e3 * report.max_late_s:.2f} ms")  # fmt: skip
    ok = worst_err < 1.0 and worst_p99 < 5.0
    print("GOAL MET" if ok else "GOAL NOT MET")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
