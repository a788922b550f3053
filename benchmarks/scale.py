"""Swarm scale on 2 cores (issue 12): every goal of the issue's table, the numpy path and the
compiled path side by side in one run, as ratios.

Run from the repository root (``--quick`` skips the 64-vehicle and the 256-teammate rows)::

    OPENBLAS_NUM_THREADS=1 nice -n 10 python benchmarks/scale.py [--quick] [--no-missions]
        [--latency-only] [--latency-rounds N]

1. One replica RK4 step (dt_ref 0.01 s) for 4/16/64/256 teammates: the numpy form (the test
   oracle, ``tests/dynamics/team_reference_oracle.py``), the compiled kernel and the compiled
   kernel before the pair list (``benchmarks/kernel_revision.py``), interleaved rounds, CPU
   seconds per step (``time.process_time``), largest state difference.  1b: the speculative
   batch's checkpoint of one vehicle of 64, before and now.
2. Vehicle-kind ticks: the point mass (full state and position-only) and ``auv`` Python steps
   (the test oracles, ``tests/agents/pointmass_oracle.py``, ``auv_oracle.py``) beside the
   compiled ticks; the flyable quadrotor's 5 ms step (numpy oracle ``compiled=False`` beside
   the compiled kernel, ``benchmarks/quadrotor_step.py``) and its mover's 10 ms tick.
3. Chapter 2 closed loop (Example 2.5.2, 20 s) fixed-step RK4, numpy loop and compiled loop,
   and the compiled Dormand-Prince 5(4) loop with SciPy's error control
   (``refswarm.agents.closed_loop_kernel.run_spacecraft_adaptive``), vs ``solve_ivp`` RK45 on
   the same projected right-hand side: CPU seconds and the final-state error of each against
   a DOP853 reference at rtol = atol = 1e-12.
4. Missions, lockstep: target-detection in-process and over Zenoh; 16/32/64 ``ideal`` and 32
   ``pointmass`` vehicles over Zenoh (one process each): clock-loop real-time factor, time to
   get every vehicle ready, vehicles lost, and per process (each vehicle's footprint line):
   start-up wall and CPU seconds, RSS at ready and peak, heavy modules imported.  One 4-vehicle
   run with the JIT in every vehicle shows what the ahead-of-time module saves.
5. Real-time decision latency p50/p99, 4 and 16 vehicles, loopback: the kernel's default
   scheduler slice for every thread (old) and a short slice for the threads carrying messages
   (new), the two teams at the same time, ``--latency-rounds`` rounds (``--latency-only``:
   this section alone; ``REFSWARM_BENCH_SLICE_US``: the new slice, default 100 us).

All timings on this shared machine are noisy; the ratios of one run are what to quote.
"""

from __future__ import annotations

import argparse
import ast
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from refswarm.agents.replica import Replica  # noqa: E402
from refswarm.missions.build import Overrides  # noqa: E402
from refswarm.missions.launcher import LaunchOptions, run_processes  # noqa: E402
from refswarm.missions.rundir import LIBRARY  # noqa: E402
from tests.dynamics import team_reference_oracle as oracle  # noqa: E402
from tests.missions.test_scale import ideal_team  # noqa: E402


def cpu_per_call(fn, budget_s: float = 0.6, min_calls: int = 5) -> float:
    calls, t0 = 0, time.process_time()
    while time.process_time() - t0 < budget_s or calls < min_calls:
        fn()
        calls += 1
    return (time.process_time() - t0) / calls


def replica_rows(sizes, rev: str | None = None) -> None:
    from kernel_revision import BEFORE_PAIR_LIST, previous_step
    from replica_step import make_plan

    rev = rev or BEFORE_PAIR_LIST

    print(
        "== 1. replica RK4 step, dt_ref = 0.01 s (CPU per step; 3 interleaved rounds, best):"
        " numpy oracle, one compiled call per step (desired trajectories, beta ramp and the"
        " four stages in the kernel), 100 steps per call (replay, advance_to)"
    )
    print(
        f"{'n':>5} {'numpy':>11} {'compiled':>11} {'speed-up':>9} {'x real time':>12}"
        f" {'batch/step':>11} {'x real time':>12} {'max|dX|':>9} {'before':>10} {'gain':>6}"
        "  goal"
    )
    print(
        f"  (before: the compiled step of {rev} (default: {BEFORE_PAIR_LIST}, no pair list,"
        " scalar pair loop), same run; gain = before / compiled)"
    )
    goals = {4: "<= 5 us", 64: "<= 50 us", 256: "<= 333 us (30x)"}
    for n in sizes:
        plan = make_plan(n)
        rep = Replica(plan, 10)
        rep.step()
        bat = Replica(plan, 200)
        M = rep.state
        X = [plan.X0.copy()]
        k = [0]

        def numpy_step():
            X[0], _ = oracle.rk4_step(X[0], k[0], M, plan)  # noqa: B023
            k[0] += 1  # noqa: B023

        def batch():
            bat.advance_to(bat.k + 100)  # noqa: B023

        prev = Replica(plan, 10)
        prev_step = previous_step(prev, rev)
        prev_step()
        old, new, many, before = [], [], [], []
        for _ in range(3):
            old.append(cpu_per_call(numpy_step, 0.4 if n < 256 else 1.0))
            new.append(cpu_per_call(rep.step, 0.4))
            many.append(cpu_per_call(batch, 0.4, 2) / 100)
            before.append(cpu_per_call(prev_step, 0.4))
        a, b = Replica(plan, 10), plan.X0.copy()
        for j in range(50):
            a.step()
            b, _ = oracle.rk4_step(b, j, plan.initial_state(), plan)
        err = float(np.max(np.abs(a.X - b)))
        o, c, m, p = min(old), min(new), min(many), min(before)
        g = goals.get(n, "")
        met = ""
        if g:
            limit = float(g.split()[1])
            met = "met" if c * 1e6 <= limit else "NOT met"
        print(
            f"{n:5d} {o * 1e6:8.1f} us {c * 1e6:8.1f} us {o / c:8.1f}x {0.01 / c:11.0f}x"
            f" {m * 1e6:8.1f} us {0.01 / m:11.0f}x {err:9.1e} {p * 1e6:7.1f} us {p / c:5.2f}x"
            f"  {g} {met}"
        )


def checkpoint_rows() -> None:
    """The speculative batch's checkpoint of one vehicle of a 64-vehicle ``ideal`` team
    in-process, at several ticks, and the journal a 50-tick batch then keeps: now
    (``missions/vehicle_process.py::_checkpoint``: the history ring shared and journalled,
    the mission states shared, the channel's own copy) beside the deep copy it replaced (its
    own ring, unwritten slots left out), same run."""
    import copy

    from refswarm.comms.reliable import ReliableChannel
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.vehicle_process import _vehicle_copy

    print(
        "\n== 1b. speculative-batch checkpoint, one vehicle of 64 `ideal` (30 s history):"
        " the previous deep copy (before) vs the shared, journalled ring (now), CPU per"
        " checkpoint + its 50-tick batch's journal"
    )
    p = Path(tempfile.mkdtemp(prefix="refswarm-scale-")) / "ideal-64.yaml"
    p.write_text(yaml.safe_dump(ideal_team(64, 40.0)))
    m, lines, _ = load(p)
    scn = build(m, lines, str(p))
    v = scn.vehicles[0]
    ep = v.channel.ep
    rep = v.replica

    def before() -> None:
        memo = {id(ep): ep, id(rep.plan): rep.plan, id(v.targets): v.targets}
        # the previous copy: every mission state and the channel's acks deep-copied too
        for value in (rep.state, rep._prog_M, rep._prog):
            memo[id(value)] = copy.deepcopy(value)
        copy.deepcopy(v, memo)

    def now() -> None:
        # the batch's journal: the slots 50 steps write, kept one by one as the ticks do
        _vehicle_copy(v, ep)
        for t in range(rep.k + 1, rep.k + 51):
            rep._writing(t, t)
        rep.end_journal()

    own = ReliableChannel.__deepcopy__
    k = 0
    for stop in (100, 1000, 3500):
        while k < stop:
            for w in scn.vehicles:
                w.tick(k)
            k += 1
        b_, c_ = [], []
        for _ in range(3):
            c_.append(cpu_per_call(now, 0.3))
            del ReliableChannel.__deepcopy__
            try:
                b_.append(cpu_per_call(before, 0.3))
            finally:
                ReliableChannel.__deepcopy__ = own
        b, c = min(b_), min(c_)
        print(
            f"  tick {k:5d}: before {b * 1e3:6.3f} ms, now {c * 1e3:6.3f} ms ({b / c:4.1f}x);"
            f" per tick of a 50-tick batch {c / 50 * 1e6:5.1f} us"
        )


def kind_rows() -> None:
    from refswarm.agents.vehicle_kinds import Setpoint, make_mover
    from tests.agents.pointmass_oracle import OraclePointMassMover

    print("\n== 2. vehicle-kind ticks (CPU per tick; numpy path = the test oracle)")
    print(f"  {'':36s} {'numpy':>10} {'compiled':>10} {'speed-up':>9} {'x real time':>12}")
    sp = Setpoint(np.zeros(2), np.array([1.0, 0.0]), np.zeros(2), np.zeros(2))
    for label, opts in (
        ("pointmass, full state (10 ms)", {}),
        ("pointmass, position only (10 ms)", {"position_only": 1}),
    ):
        old = OraclePointMassMover(2, np.zeros(2), np.array([1.0, 0.0]), dict(opts))
        new = make_mover("pointmass", 2, np.zeros(2), np.array([1.0, 0.0]), opts)
        new.step(sp, 0.01, sp)  # compile or load the kernel outside the timing
        o = cpu_per_call(lambda: old.step(sp, 0.01, sp)) * 1e6  # noqa: B023
        c = cpu_per_call(lambda: new.step(sp, 0.01, sp)) * 1e6  # noqa: B023
        print(
            f"  {label:36s} {o:7.1f} us {c:7.1f} us {o / c:8.1f}x {1e4 / c:11.0f}x (goal <= 50 us)"
        )
    from tests.agents.auv_oracle import OracleAuvMover

    old = OracleAuvMover(2, np.zeros(2), np.array([1.0, 0.0]), {"seed": 1})
    new = make_mover("auv", 2, np.zeros(2), np.array([1.0, 0.0]), {"seed": 1})

    def tick(mv):  # the runner records the applied tau every tick
        mv.step(sp, 0.01, sp)
        mv.control()

    tick(new)  # compile or load the kernel outside the timing
    o = cpu_per_call(lambda: tick(old)) * 1e6
    c = cpu_per_call(lambda: tick(new)) * 1e6
    print(
        f"  {'auv (10 ms)':36s} {o:7.1f} us {c:7.1f} us {o / c:8.1f}x {1e4 / c:11.0f}x (goal >= 100x)"
    )
    auv_mission_row()
    from quadrotor_step import GOAL_US, step_costs

    us = step_costs(0.005, steps=600)
    o, c = us["numpy step"], us["compiled step"]
    met = "met" if c <= GOAL_US else "NOT met"
    print(
        f"  {'flyable quadrotor step (5 ms)':36s} {o:7.1f} us {c:7.1f} us {o / c:8.1f}x"
        f" {5e3 / c:11.0f}x (goal <= {GOAL_US:.0f} us: {met})"
    )
    mo, mc = us["mover tick (10 ms), numpy"], us["mover tick (10 ms), compiled"]
    print(
        f"  {'quadrotor mover tick (10 ms, 2 steps)':36s} {mo:7.1f} us {mc:7.1f} us"
        f" {mo / mc:8.1f}x {1e4 / mc:11.0f}x"
    )
    quadrotor_mission_row()


def _in_process_rtf(mission: str, duration_s: float, oracle) -> dict[str, float]:
    """Per-vehicle real-time factor per CPU second of a bundled mission in one process, with
    ``oracle(scn)`` swapping in the vehicles' reference step ("oracle") and as built
    ("compiled")."""
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.runner import run

    path = LIBRARY / f"{mission}.yaml"
    out = {}
    for label in ("oracle", "compiled"):
        m, lines, _ = load(path)
        scn = build(m, lines, str(path), Overrides(duration_s=duration_s))
        if label == "oracle":
            oracle(scn)
        c0 = time.process_time()
        run(scn)
        out[label] = duration_s * len(scn.vehicles) / (time.process_time() - c0)
    return out


def quadrotor_mission_row(duration_s: float = 10.0) -> None:
    """The bundled target-detection-quadrotor mission in one process: per-vehicle real-time
    factor per CPU second with the numpy step (the oracle) and with the compiled step."""
    from refswarm.agents.quadrotor_flight import FlyableQuadrotor

    def numpy_step(scn) -> None:
        for v in scn.vehicles:
            q = v.mover.vehicle
            v.mover.vehicle = FlyableQuadrotor(q.config, q.plant, q.x.copy(), compiled=False)

    out = _in_process_rtf("target-detection-quadrotor", duration_s, numpy_step)
    print(
        f"  {'target-detection-quadrotor, per vehicle':36s} x{out['oracle']:5.0f} (numpy step) "
        f"x{out['compiled']:5.0f} (compiled) real time per CPU second, in process"
    )


def auv_mission_row(duration_s: float = 10.0) -> None:
    """The bundled auv-target-detection mission in one process: per-vehicle real-time factor
    per CPU second, with the vehicles' Python step (the oracle) and with the compiled tick."""
    from tests.agents.auv_oracle import OracleAuvMover

    def python_step(scn) -> None:
        for v in scn.vehicles:
            v.mover.__class__ = OracleAuvMover

    out = _in_process_rtf("auv-target-detection", duration_s, python_step)
    print(
        f"  {'auv-target-detection, per vehicle':36s} x{out['oracle']:5.0f} (Python step) "
        f"x{out['compiled']:5.0f} (compiled) real time per CPU second, in process (goal >= 100x)"
    )


def ch2_rows() -> None:
    import ch2_closed_loop as C

    from refswarm.agents.closed_loop_kernel import run_spacecraft, run_spacecraft_adaptive
    from refswarm.missions.reproduce.ch2_setups import spacecraft

    def cpu(fn):
        t0 = time.process_time()
        out = fn()
        return time.process_time() - t0, out

    print("\n== 3. Chapter 2 closed loop (Example 2.5.2, 20 s): fixed-step RK4 vs solve_ivp")
    print("   (CPU seconds; final-state error = max |z(20) - DOP853 rtol=atol=1e-12|, x / all z)")
    ref, _ = C.run_solve_ivp("DOP853", 1e-12, 1e-12)
    run_spacecraft(spacecraft(True), 5e-3)  # compile or load the kernel outside the timing
    t_ivp, (z_ivp, nfev) = cpu(lambda: C.run_solve_ivp())

    def err(z):
        return f"{np.max(np.abs(z[:3] - ref[:3])):.1e} / {np.max(np.abs(z - ref)):.1e}"

    print(f"  solve_ivp RK45 rtol 1e-6:      {t_ivp:6.3f} s  error {err(z_ivp)}  ({nfev} rhs)")
    run_spacecraft_adaptive(spacecraft(True), horizon=0.5)  # compile or load outside the timing
    t_ivp = min(t_ivp, *(cpu(lambda: C.run_solve_ivp())[0] for _ in range(2)))
    for rtol, atol in ((1e-6, 1e-9), (1e-7, 1e-10)):
        runs = [
            cpu(lambda r=rtol, a=atol: run_spacecraft_adaptive(spacecraft(True), r, a))
            for _ in range(3)
        ]
        t_dp = min(t for t, _ in runs)
        z_dp, counts = runs[-1][1]
        print(
            f"  Dormand-Prince 5(4) compiled, rtol {rtol:.0e}: {t_dp:6.3f} s  error {err(z_dp)}"
            f"  ({counts['nfev']} rhs) -> {t_ivp / t_dp:5.1f}x solve_ivp (best of 3 each; goal"
            " >= 10x at equal or better error)"
        )
    for h in (5e-3, 2e-3, 1e-3):
        t_rk, z_rk = cpu(lambda: C.run_refswarm(h))  # noqa: B023
        t_c, z_c = cpu(lambda: run_spacecraft(spacecraft(True), h))  # noqa: B023
        print(
            f"  RK4 h = {h * 1e3:.0f} ms numpy loop:      {t_rk:6.3f} s  error {err(z_rk)}"
            f"  -> {t_ivp / t_rk:5.2f}x solve_ivp\n"
            f"  RK4 h = {h * 1e3:.0f} ms compiled loop:   {t_c:6.3f} s  error {err(z_c)}"
            f"  -> {t_ivp / t_c:5.2f}x solve_ivp (goal >= 10x at equal or better error)"
        )


def footprints(log_dir: Path) -> list[dict]:
    """The ``footprint`` line of every vehicle log (start-up, RSS, modules)."""
    out = []
    for log in sorted(log_dir.glob("vehicle-*.log")):
        for line in log.read_text().splitlines():
            if ": footprint " in line:
                out.append(ast.literal_eval(line.split(": footprint ", 1)[1]))
    return out


def _cpu_all() -> float:
    """CPU seconds of this process and of its reaped children (the vehicle processes)."""
    import resource

    me = resource.getrusage(resource.RUSAGE_SELF)
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


def zenoh_row(label: str, path: Path, duration: float, env: dict | None = None) -> None:
    logs = Path(tempfile.mkdtemp(prefix="refswarm-scale-"))
    saved = dict(os.environ)
    os.environ.update(env or {})
    try:
        c0 = _cpu_all()
        t0 = time.perf_counter()
        res, fig = run_processes(path, Overrides(duration_s=duration), LaunchOptions(log_dir=logs))
        total = time.perf_counter() - t0
        cpu = _cpu_all() - c0
    finally:
        os.environ.clear()
        os.environ.update(saved)
    fp = footprints(logs)
    lost = fig["vehicles_crashed"]

    def mx(key):
        return max(p[key] for p in fp) if fp else float("nan")

    heavy = sorted({m for p in fp for m in p["heavy_modules"]})
    print(
        f"  {label:30s} x{duration / res.wall_s:6.2f} real time (clock loop {res.wall_s:6.1f} s,"
        f" all ready {fig['join_s']:5.1f} s, total {total:5.1f} s) lost {len(lost)}; per process:"
        f" ready <= {mx('ready_s'):4.1f} s wall / {mx('ready_cpu_s'):4.2f} s CPU, RSS at ready"
        f" <= {mx('ready_rss_mb'):5.1f} MB, peak <= {mx('peak_rss_mb'):5.1f} MB, kernels"
        f" {fig['kernels']}, heavy {heavy}"
    )
    print(
        f"  {'':30s} CPU of launcher + vehicles {cpu:6.1f} s: x{2.0 * duration / cpu:5.2f} real"
        " time if the run had both cores to itself (start-up included)"
    )


def inproc_row(label: str, path: Path) -> None:
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.runner import run

    m, lines, _ = load(path)
    scn = build(m, lines, str(path), Overrides())
    c0 = time.process_time()
    res = run(scn)
    cpu = time.process_time() - c0
    print(
        f"  {label:30s} x{m.duration_s / res.wall_s:6.2f} real time ({res.wall_s:.1f} s wall);"
        f" x{m.duration_s / cpu:6.2f} per CPU second ({cpu:.1f} s CPU, one core)"
    )


def mission_rows(quick: bool) -> None:
    from zenoh_team import generated_team

    print("\n== 4. missions, lockstep")
    tmp = Path(tempfile.mkdtemp(prefix="refswarm-scale-"))
    td = LIBRARY / "target-detection.yaml"
    inproc_row("target-detection in-process", td)
    zenoh_row("target-detection over Zenoh", td, 60.0)
    empty = tmp / "no-aot"
    empty.mkdir()
    zenoh_row("(same, JIT in every vehicle)", td, 20.0, {"REFSWARM_KERNELS": str(empty)})
    for n in (16, 32) + (() if quick else (64,)):
        p = tmp / f"ideal-{n}.yaml"
        p.write_text(yaml.safe_dump(ideal_team(n, 10.0)))
        zenoh_row(f"{n} ideal over Zenoh", p, 10.0)
    p = tmp / "pm-32.yaml"
    p.write_text(yaml.safe_dump(generated_team(32, "pointmass", 10.0, None)))
    zenoh_row("32 pointmass over Zenoh", p, 10.0)


def latency_child(mission: str) -> None:
    """One real-time run (``--latency-child``): print its delivery latencies as JSON."""
    import json

    try:
        res, fig = run_processes(Path(mission), Overrides(), LaunchOptions(realtime=True))
        out = {"lat": fig["delivery_latency_s"], "lost": len(fig["vehicles_crashed"])}
    except BaseException as exc:  # noqa: BLE001 - a run that fails under load: say how
        out = {"error": " ".join(str(exc).split())[:200]}
    print("LATENCY " + json.dumps(out), flush=True)


def latency_rows(rounds: int = 2) -> None:
    """Section 5, old and new side by side: in each round the two teams run *at the same
    time* (two launchers, each with its own vehicles), so both see the same load: every
    thread with the kernel's default scheduler slice (old, ``REFSWARM_LINK_SLICE_US=0``)
    and the threads carrying messages (Zenoh's, the pumps) with a short slice (new,
    ``refswarm.comms.thread_slice``)."""
    import json
    import subprocess

    from zenoh_team import generated_team

    from refswarm.comms.thread_slice import SLICE_ENV

    new_us = os.environ.get("REFSWARM_BENCH_SLICE_US", "100")
    print(
        "\n== 5. real-time decision latency (loopback, a decision every 0.25 s; sender's put to"
        " the receiver's Python thread): default scheduler slice (old) vs a"
        f" {new_us} us slice for the threads carrying messages (new), both teams at the same"
        f" time, {rounds} rounds"
    )
    tmp = Path(tempfile.mkdtemp(prefix="refswarm-scale-"))
    goals = {4: 5.0, 16: 10.0}
    pooled: dict[tuple, list] = {}
    for rnd in range(rounds):
        for n in (4, 16):
            p = tmp / f"lat-{n}.yaml"
            p.write_text(yaml.safe_dump(generated_team(n, "ideal", 15.0, 0.25)))
            load0 = os.getloadavg()[0]
            procs = {}
            for label, us in (("old", "0"), ("new", new_us)):
                env = dict(os.environ, **{SLICE_ENV: us})
                procs[label] = subprocess.Popen(
                    [sys.executable, __file__, "--latency-child", str(p)],
                    env=env,
                    stdout=subprocess.PIPE,
                    text=True,
                )
            outs = {k: pr.communicate()[0] for k, pr in procs.items()}
            load = 0.5 * (load0 + os.getloadavg()[0])
            for label, text in outs.items():
                lines = [ln for ln in text.splitlines() if ln.startswith("LATENCY ")]
                out = json.loads(lines[-1][8:]) if lines else {"error": "no answer"}
                if "error" in out:
                    print(f"  round {rnd} {n:2d} vehicles, {label}: run failed: {out['error']}")
                    continue
                for kind, st in out["lat"].items():
                    pooled.setdefault((n, kind, label), []).append(st)
                    p99 = 1e3 * st["p99"]
                    met = "met" if p99 < goals[n] else "NOT met"
                    print(
                        f"  round {rnd} {n:2d} vehicles, {label} {kind}: {st['count']:5d}"
                        f" deliveries  p50 {1e3 * st['p50']:6.2f} ms  p99 {p99:6.2f} ms  max"
                        f" {1e3 * st['max']:6.1f} ms  (goal p99 < {goals[n]:.0f} ms: {met};"
                        f" load {load:.1f}; lost {out['lost']})",
                        flush=True,
                    )
    print("  median over rounds (p50 / p99, ms):")
    for (n, kind, label), sts in sorted(pooled.items()):
        print(
            f"  {n:2d} vehicles {kind} {label}: p50 {1e3 * np.median([s['p50'] for s in sts]):6.2f}"
            f"  p99 {1e3 * np.median([s['p99'] for s in sts]):6.2f}  ({len(sts)} rounds)"
        )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-missions", action="store_true")
    ap.add_argument("--missions-only", action="store_true")
    ap.add_argument("--latency-only", action="store_true", help="section 5 only")
    ap.add_argument("--latency-rounds", type=int, default=2)
    ap.add_argument("--latency-child", help=argparse.SUPPRESS)
    ap.add_argument("--before", help="git revision of the 'before' replica kernel (section 1)")
    a = ap.parse_args()
    if a.latency_child:
        latency_child(a.latency_child)
        return
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    if a.latency_only:
        latency_rows(a.latency_rounds)
        print(f"load average {os.getloadavg()[0]:.1f}")
        return
    if not a.missions_only:
        replica_rows((4, 16, 64) if a.quick else (4, 16, 64, 256), a.before)
        checkpoint_rows()
        kind_rows()
        ch2_rows()
    if not a.no_missions:
        mission_rows(a.quick)
        latency_rows(a.latency_rounds)
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
