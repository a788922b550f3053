"""Real-time factors of the marine vehicles (issue 7): run with OPENBLAS_NUM_THREADS=1.

1. ``ch6-indirect-circle``: the Sec. 6.4 closed loop (one vehicle, 46 states) over 60 s at the
   spec's RK4 step of 1 ms and at the reproduction's 2 ms, and how far apart the two runs are
   (the largest difference of the vehicle state on a common 0.1 s grid, and the number of
   significant digits it leaves).
2. One ``auv`` mover (agents/auv_kind.py) following a wave at the missions' 10 ms tick.
3. The bundled ``auv-target-detection`` mission (4 vehicles, 200 s), whole-mission factor and
   per vehicle (factor x vehicles).

Usage: ``python benchmarks/marine_rtf.py [--skip-mission]``
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import refswarm.agents.auv_kind  # noqa: E402,F401
from refswarm.agents.vehicle_kinds import Setpoint, make_mover  # noqa: E402
from refswarm.missions.reproduce.ch5_6 import indirect_loop  # noqa: E402


def _wave(t):
    w = 2 * math.pi / 60.0
    return Setpoint(
        np.array([0.5 * t, 4 * math.sin(w * t)]),
        np.array([0.5, 4 * w * math.cos(w * t)]),
        np.array([0.0, -4 * w * w * math.sin(w * t)]),
        np.zeros(2),
    )


def main() -> None:
    runs = {}
    for h in (1e-3, 2e-3):
        t0 = time.perf_counter()
        runs[h] = indirect_loop("circle").run(60.0, h, every=int(round(0.1 / h)))
        el = time.perf_counter() - t0
        print(
            f"ch6-indirect-circle  h = {h * 1e3:.0f} ms: {el:6.2f} s wall, {60.0 / el:6.1f}x real time"
        )
    a, b = runs[1e-3].x[:, :6], runs[2e-3].x[:, :6]
    diff = float(np.abs(a - b).max())
    scale = float(np.abs(a).max())
    print(
        f"  1 ms vs 2 ms: max |d(x, y, psi, u, v, r)| = {diff:.2e} (state scale {scale:.2f}: "
        f"{-math.log10(diff / scale):.1f} significant digits)"
    )
    s0 = _wave(0.0)
    m = make_mover("auv", 2, s0.p, s0.v, {"seed": 1})
    t0 = time.perf_counter()
    for k in range(6000):
        m.step(_wave(k * 0.01), 0.01, _wave((k + 1) * 0.01))
    el = time.perf_counter() - t0
    print(f"auv mover alone (10 ms tick, 60 s): {el:6.2f} s wall, {60.0 / el:6.1f}x real time")
    if "--skip-mission" in sys.argv:
        return
    from refswarm.missions.rundir import run_mission

    print("auv-target-detection: running ...", flush=True)
    import tempfile

    lib = Path(__file__).resolve().parents[1] / "missions" / "library"
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        score, _, _ = run_mission(lib / "auv-target-detection.yaml", out=tmp, plot=False)
        el = time.perf_counter() - t0
    print(
        f"auv-target-detection (4 vehicles, 200 s): {el:6.1f} s wall, {200.0 / el:5.1f}x "
        f"real time, {4 * 200.0 / el:5.1f}x per vehicle; passed = {score.get('passed')}"
    )


if __name__ == "__main__":
    main()
