"""Benchmark: cost of the Chapters 7-9 observers per right-hand-side evaluation, and of a
position-only point-mass vehicle tick against the full-state one (issue 8, part 6).

Run:  OPENBLAS_NUM_THREADS=1 python benchmarks/observer_step.py [--mission]
``--mission`` also runs the bundled target-detection-position-only and
target-detection-pointmass missions and prints their real-time factors.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from refswarm.agents.vehicle_kinds import Setpoint, make_mover  # noqa: E402
from refswarm.missions.reproduce import ch7_9_setups as S  # noqa: E402


def per_call(fn, n: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mission", action="store_true")
    ap.add_argument("-n", type=int, default=2000)
    a = ap.parse_args()
    print("controller evaluate() per call (one RK4 stage), microseconds")
    for name, setup in (
        ("Thm 7.3.1 observer, Ex. 7.4.1 (m=p=1)", S.ch7_ex1()),
        ("Thm 7.3.1 observer, Ex. 7.4.2 (m=2, p=1)", S.ch7_ex2()),
        ("Thm 7.3.1 observer, helicopter (m=p=3)", S.ch7_ex3()),
        ("Thm 8.3.1+8.4.1, Ex. 8.5.1", S.ch8_ex1()),
        ("Thm 8.3.1+8.4.1, Ex. 8.5.2 (q=1)", S.ch8_ex2()),
        ("Cor 9.3.1+9.4.1, Ex. 9.5.1", S.ch9_ex1()),
        ("Cor 9.3.1+9.4.1, Ex. 9.5.3", S.ch9_ex3()),
    ):
        x, s = setup.x0, setup.s0
        us = per_call(lambda: setup.evaluate(0.1, s, x), a.n) * 1e6  # noqa: B023
        full = np.concatenate([x, s])
        us_rhs = per_call(lambda: setup.rhs(0.1, full), a.n) * 1e6  # noqa: B023
        print(f"  {name:44s} {us:8.1f}   (closed-loop rhs {us_rhs:8.1f})")

    sp = Setpoint(np.zeros(2), np.array([1.0, 0.0]), np.zeros(2), np.zeros(2))
    print("point-mass vehicle tick (dt_ref = 10 ms, 4 RK4 stages), microseconds")
    for label, opts in (("full state", {}), ("position only (Ch. 7)", {"position_only": 1})):
        mv = make_mover("pointmass", 2, np.zeros(2), np.array([1.0, 0.0]), opts)
        us = per_call(lambda: mv.step(sp, 0.01, sp), a.n // 4) * 1e6  # noqa: B023
        print(f"  {label:44s} {us:8.1f}   (real-time factor of one vehicle {1e4 / us:7.1f})")

    if a.mission:
        from refswarm.missions.build import Overrides, build
        from refswarm.missions.loader import load
        from refswarm.missions.rundir import LIBRARY
        from refswarm.missions.runner import run

        for name in ("target-detection-pointmass", "target-detection-position-only"):
            path = LIBRARY / f"{name}.yaml"
            mission, lines, _ = load(path)
            scn = build(mission, lines, str(path), Overrides())
            t0 = time.perf_counter()
            run(scn)
            wall = time.perf_counter() - t0
            print(f"  {name:44s} {mission.duration_s / wall:6.2f} x real time ({wall:.1f} s)")


if __name__ == "__main__":
    main()
