"""Benchmark: one replica step (RK4 of (10.5)-(10.8) for n teammates), vectorised vs a plain
per-pair loop of the same equations, and the real-time factor of every bundled mission.

Run:  OPENBLAS_NUM_THREADS=1 python benchmarks/replica_step.py [--no-missions]
Goal (issue 4): the 64-teammate replica at least 30x faster than real time at dt_ref = 0.01 s.

Every figure is measured in the run that prints it: per n, the wall time of one vectorised
step (``Replica.step``), of one step of the per-pair loop (the baseline, same equations, same
run), their ratio, the vectorised step's real-time factor (goal: >= 30 at n = 64; the printed
``x real time`` column says whether it is met on the machine at hand) and the largest
difference between the two states after the same number of steps (the two sum in different
orders, so round-off, not zero).  The timings are wall-clock on a possibly shared machine:
compare the columns of one run, not figures across runs.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from refswarm.agents.plan import Action, TaskDef, TeamPlan  # noqa: E402
from refswarm.agents.replica import Replica  # noqa: E402
from refswarm.dynamics.team_reference import ReferenceParameters  # noqa: E402
from refswarm.dynamics.trajectories import Sinusoid  # noqa: E402
from tests.dynamics.team_reference_oracle import collision_force_loop  # noqa: E402


def make_plan(n: int) -> TeamPlan:
    rng = np.random.default_rng(n)
    params = ReferenceParameters(zeta=np.full(n, 0.9), omega0=np.full(n, 0.7))
    path = Sinusoid(np.zeros(2), np.array([1.0, 0.0]), np.array([0.0, 8.0]), 20.0)
    side = int(np.ceil(np.sqrt(n)))
    grid = np.array([[i % side, i // side] for i in range(n)], dtype=float) * 1.0
    X0 = np.zeros((n, 4))
    X0[:, :2] = grid - grid.mean(axis=0) + rng.uniform(-0.05, 0.05, (n, 2))
    X0[:, 2] = 1.0
    obstacles = np.array([[4.0, 5.5], [8.0, 3.0], [10.0, -0.5], [13.0, -5.0]])
    tasks = {1: TaskDef(1, "go", (Action("all", lambda i, p: path),))}
    return TeamPlan(tuple(range(1, n + 1)), 0.01, params, 0.5, obstacles, X0, (path,) * n, tasks)


def loop_rhs(t, X, plan: TeamPlan, path) -> np.ndarray:
    """(10.1)+(10.4)+(10.7)+(10.8) with Python loops over vehicles, pairs and obstacles."""
    n = plan.n
    p = plan.params
    pd, vd, ad = path(t)
    mask = np.ones((n, n), dtype=bool)
    fc = collision_force_loop(X[:, :2], p.alpha, 0.5, p.r_cut, mask)
    out = np.empty_like(X)
    R2 = p.r_obstacle**2
    for i in range(n):
        acc = [0.0, 0.0]
        for k in range(2):
            acc[k] = (
                ad[k]
                + p.damping[i, 0] * (vd[k] - X[i, 2 + k])
                + p.stiffness[i, 0] * (pd[k] - X[i, k])
                + fc[i, k]
            )
        for o in plan.obstacles:
            dx, dy = X[i, 0] - o[0], X[i, 1] - o[1]
            d2 = dx * dx + dy * dy
            if d2 < R2:
                d = d2**0.5
                mag = p.gamma * (1.0 / d2 - 1.0 / R2) / d
                acc[0] += mag * dx
                acc[1] += mag * dy
        out[i, :2] = X[i, 2:]
        out[i, 2:] = acc
    return out


def loop_step(k, X, plan, path):
    h = plan.dt
    t = k * h
    k1 = loop_rhs(t, X, plan, path)
    k2 = loop_rhs(t + 0.5 * h, X + 0.5 * h * k1, plan, path)
    k3 = loop_rhs(t + 0.5 * h, X + 0.5 * h * k2, plan, path)
    k4 = loop_rhs(t + h, X + h * k3, plan, path)
    return X + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)


def bench_replica(n: int, budget_s: float = 1.5) -> tuple[float, float, float]:
    plan = make_plan(n)
    rep = Replica(plan, 10)
    rep.step()
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < budget_s or steps < 5:
        rep.step()
        steps += 1
    vec = (time.perf_counter() - t0) / steps
    path = plan.initial_trajectories[0]
    X = plan.X0.copy()
    Xv = Replica(plan, 10)
    loops, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < budget_s or loops < 2:
        X = loop_step(loops, X, plan, path)
        loops += 1
    loop = (time.perf_counter() - t0) / loops
    Xv.advance_to(loops)
    err = float(np.max(np.abs(Xv.X - X)))
    return vec, loop, err


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-missions", action="store_true")
    args = ap.parse_args()
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print("replica step (RK4, 4 right-hand sides), dt_ref = 0.01 s")
    print(
        f"{'n':>5} {'vectorised':>12} {'per-pair loop':>14} {'ratio':>7} {'x real time':>12} {'max |diff|':>11}"
    )
    for n in (4, 16, 64, 256):
        vec, loop, err = bench_replica(n)
        print(
            f"{n:5d} {vec * 1e3:9.3f} ms {loop * 1e3:11.3f} ms {loop / vec:7.1f} "
            f"{0.01 / vec:12.1f} {err:11.2e}"
        )
    if args.no_missions:
        return
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.rundir import bundled
    from refswarm.missions.runner import run

    print("\nbundled missions (in-process, every vehicle integrates the whole team)")
    print(f"{'mission':34s} {'sim s':>6} {'wall s':>7} {'x real time':>12}")
    for p in bundled():
        m, lines, _ = load(p)
        scn = build(m, lines, str(p))
        res = run(scn)
        dur = scn.n_ticks * scn.plan.dt
        print(f"{p.stem:34s} {dur:6.0f} {res.wall_s:7.2f} {dur / res.wall_s:12.1f}")


if __name__ == "__main__":
    main()
