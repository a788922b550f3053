"""Benchmark of the flyable quadrotor (controller + plant) on one core.

Prints, all measured in the same run: a profile of one numpy vehicle step (the oracle,
``FlyableQuadrotor(..., compiled=False)``) broken down by function; the CPU cost of each numpy
component in its straightforward form (two full controller evaluations per sample, the plant's
RK4 over four ``derivative()`` calls) next to the form the numpy step uses (one evaluation, the
affine map only at saturated samples; the held-input ``step_held``); the numpy step and the
compiled step (:mod:`refswarm.agents.quadrotor_tick`, one kernel call per step) side by side,
interleaved rounds, with their ratio and the issue-12 goal (<= 10 us per 5 ms step) met or
not, also for the mission mover's 10 ms tick; steps per second and the real-time factor of
``ch3-quadrotor-position`` (compiled).  ``--dt 0.002`` prints the same for the 500 Hz variant.
Timings are CPU time (``time.process_time``, best of a few batches) on a possibly shared
machine: compare the rows of one run, not figures across runs or machines.

Run from the repository root:  ``OPENBLAS_NUM_THREADS=1 python benchmarks/quadrotor_step.py``
(``--quick`` for a shorter run, ``--dt 0.002`` for the 500 Hz variant).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from refswarm.agents.quadrotor_flight import FlyableQuadrotor, flyable_configuration  # noqa: E402
from refswarm.dynamics.integrate import rk4_step  # noqa: E402
from refswarm.dynamics.quadrotor import Quadrotor, QuadrotorParams, hover_state, perturbed  # noqa: E402
from refswarm.missions.reproduce.ch3 import circle_setpoint, run_circle  # noqa: E402

#: The issue-12 goal for one flyable step (5 ms), CPU microseconds.
GOAL_US = 10.0


def _vehicle(dt: float, compiled: bool = True) -> FlyableQuadrotor:
    nominal = QuadrotorParams(convention="P")
    cfg = flyable_configuration(nominal, dt=dt)
    x0 = hover_state(nominal, circle_setpoint(0.0).position)
    return FlyableQuadrotor(cfg, Quadrotor(perturbed(nominal)), x0, compiled=compiled)


def step_costs(dt: float = 0.005, steps: int = 1000, rounds: int = 5) -> dict[str, float]:
    """CPU microseconds per call, best of ``rounds`` interleaved rounds of ``steps`` calls
    each (the circle, setpoints prebuilt, 400 steps in): numpy step, compiled step, compiled
    step from a packed setpoint (what the mission mover calls), and the mover's 10 ms tick
    (two steps) with the numpy and with the compiled vehicle."""
    from refswarm.agents.vehicle_kinds import QuadrotorMover, Setpoint

    old, new = _vehicle(dt, compiled=False), _vehicle(dt)
    for _ in range(400):  # leave the initial transient
        sp = circle_setpoint(old.t)
        old.step(sp)
        new.step(sp)
    sps = [circle_setpoint(old.t + k * dt) for k in range(steps)]
    packed = []
    for sp in sps:
        row = np.empty(10)
        row[0:3], row[3:6], row[6:9], row[9] = sp.position, sp.velocity, sp.acceleration, sp.yaw
        packed.append(row)
    mv_old = QuadrotorMover(2, np.zeros(2), np.array([1.0, 0.0]), {})
    mv_old.vehicle = FlyableQuadrotor(
        mv_old.cfg, mv_old.vehicle.plant, mv_old.vehicle.x.copy(), compiled=False
    )
    mv_new = QuadrotorMover(2, np.zeros(2), np.array([1.0, 0.0]), {})
    tsp = [
        Setpoint(np.array([k * 0.01, 0.0]), np.array([1.0, 0.0]), np.zeros(2), np.zeros(2))
        for k in range(steps // 2)
    ]

    def run_steps(veh):
        for sp in sps:
            veh.step(sp)

    def run_packed(veh):
        for row in packed:
            veh.advance(row)

    def run_mover(mv):
        for sp in tsp:
            mv.step(sp, 0.01, sp)

    cases = {
        "numpy step": (lambda: run_steps(old), steps),
        "compiled step": (lambda: run_steps(new), steps),
        "compiled step, packed setpoint": (lambda: run_packed(new), steps),
        "mover tick (10 ms), numpy": (lambda: run_mover(mv_old), len(tsp)),
        "mover tick (10 ms), compiled": (lambda: run_mover(mv_new), len(tsp)),
    }
    best = dict.fromkeys(cases, float("inf"))
    for _ in range(rounds):
        for name, (fn, n) in cases.items():
            t0 = time.process_time()
            fn()
            best[name] = min(best[name], (time.process_time() - t0) / n * 1e6)
    return best


def side_by_side(dt: float, steps: int) -> dict[str, float]:
    us = step_costs(dt, steps)
    o, c = us["numpy step"], us["compiled step"]
    verdict = "met" if c <= GOAL_US else "NOT met"
    print(
        f"\nflyable step at dt = {dt * 1e3:.0f} ms, CPU us per call (best of 5 interleaved rounds)"
    )
    print(f"  {'':34s} {'numpy':>9} {'compiled':>9} {'ratio':>7}")
    print(f"  {'FlyableQuadrotor.step':34s} {o:9.1f} {c:9.1f} {o / c:6.1f}x  "
          f"(goal <= {GOAL_US:.0f} us: {verdict})")  # fmt: skip
    p = us["compiled step, packed setpoint"]
    print(f"  {'  same, packed setpoint (advance)':34s} {'':9s} {p:9.1f} {o / p:6.1f}x")
    mo, mc = us["mover tick (10 ms), numpy"], us["mover tick (10 ms), compiled"]
    print(f"  {'QuadrotorMover.step (2 steps)':34s} {mo:9.1f} {mc:9.1f} {mo / mc:6.1f}x  "
          f"({1e4 / mc:.0f}x real time per vehicle)")  # fmt: skip
    return us


def _per_call(fn, n: int, repeats: int = 5) -> float:
    """Best of ``repeats`` batches of process CPU time (the machine is shared)."""
    fn()
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        for _ in range(n // repeats):
            fn()
        best = min(best, (time.process_time() - start) / (n // repeats))
    return best * 1e6


def components(dt: float, n: int) -> None:
    veh = _vehicle(dt, compiled=False)
    for _ in range(400):  # leave the initial transient
        veh.step(circle_setpoint(veh.t))
    z = veh.state
    x = z[:16].copy()
    xc = z[veh.i_ctrl].copy()
    ctrl = veh.controller
    plant = veh.plant
    p2 = veh.p2.copy()
    rs = np.array([0.01, -0.02, 0.0, -10.0])
    sp = circle_setpoint(veh.t)

    def ctrl_before():  # p2* from one evaluation at r_s = 0, then a second for the rates
        ctrl.evaluate(xc, x, np.zeros(4))
        ctrl.evaluate(xc, x, rs)

    def ctrl_after():  # what vehicle.step does at an unsaturated sample
        ctrl.evaluate_cached(xc, x, rs)

    def ctrl_saturated():  # ... and at a sample whose command leaves the box
        _dxc, _p2, sample = ctrl.evaluate_cached(xc, x, rs)
        ctrl.affine_map(xc, sample)
        ctrl.evaluate_with(xc, x, 0.9 * rs, sample)

    def plant_before():
        rk4_step(lambda t, y: plant.derivative(t, y, p2), 0.0, x, dt)

    def plant_after():
        plant.step_held(x, p2, dt)

    rows = [
        ("controller, two full evaluations", _per_call(ctrl_before, n)),
        ("controller, one evaluation (unsaturated)", _per_call(ctrl_after, n)),
        ("controller, + affine map + re-evaluation", _per_call(ctrl_saturated, n)),
        ("plant RK4, 4 x derivative()", _per_call(plant_before, n)),
        ("plant RK4, step_held()", _per_call(plant_after, n)),
        ("outer loop + reference input", _per_call(lambda: veh.reference_input(z, sp), n)),
        ("setpoint construction (circle)", _per_call(lambda: circle_setpoint(1.0), n)),
    ]
    print("\nnumpy component costs [us per call]")
    for name, us in rows:
        print(f"  {name:42s} {us:8.1f}")


def profile(dt: float, n: int) -> None:
    veh = _vehicle(dt, compiled=False)
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(n):
        veh.step(circle_setpoint(veh.t))
    prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(12)
    print(f"\nprofile of {n} numpy steps (cProfile inflates small calls; relative shares matter)")
    for line in buf.getvalue().splitlines():
        if line.strip() and ("/" in line or "ncalls" in line or "{" in line):
            print("  " + line.strip()[:150])


def throughput(dt: float, n: int, repeats: int = 3) -> float:
    wall = float("inf")
    sps = [circle_setpoint(k * dt) for k in range(n)]
    for _ in range(repeats):
        veh = _vehicle(dt)
        start = time.process_time()
        for sp in sps:
            veh.step(sp)
        wall = min(wall, time.process_time() - start)
    rate = n / wall
    print(
        f"\ncompiled vehicle.step at dt = {dt * 1e3:.0f} ms: {rate:,.0f} steps/s "
        f"({wall / n * 1e6:.1f} us CPU/step, setpoints prebuilt, best of {repeats}) "
        f"-> {rate * dt:.1f}x real time"
    )
    return rate


def realtime_factor(dt: float, horizon: float, repeats: int = 3) -> float:
    total = cpu = float("inf")
    for _ in range(repeats):
        start, c0 = time.perf_counter(), time.process_time()
        run_circle(horizon=horizon, dt=dt)
        total = min(total, time.perf_counter() - start)
        cpu = min(cpu, time.process_time() - c0)
    rtf = horizon / cpu
    print(
        f"ch3-quadrotor-position (compiled step) over {horizon:.0f} s at dt = {dt * 1e3:.0f} ms: "
        f"CPU {cpu:.2f} s, wall {total:.2f} s (incl. setpoints and recording) "
        f"-> real-time factor {rtf:.1f}x on CPU time, {horizon / total:.1f}x on wall time "
        f"(best of {repeats})"
    )
    return rtf


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--dt", type=float, default=None)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    dt = args.dt if args.dt else flyable_configuration().dt
    n = 2000 if args.quick else 6000
    t0 = time.perf_counter()
    import_cost = time.perf_counter() - t0
    print(
        f"numpy {np.__version__}, python {sys.version.split()[0]}, one thread; "
        f"imports done ({import_cost:.2f} s)"
    )
    profile(dt, n // 3)
    components(dt, n // 3)
    side_by_side(dt, n // 3)
    throughput(dt, n)
    realtime_factor(dt, 20.0 if args.quick else 60.0)


if __name__ == "__main__":
    main()
