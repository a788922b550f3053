"""Benchmark: the Example 2.5.2 closed loop (saturated spacecraft, Theorem 2.4.1, 20 s) three ways.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 python benchmarks/ch2_closed_loop.py [--steps 1e-3,2e-3,5e-3]
        [--profile] [--no-control]

1. refswarm's fixed-step RK4 loop, ``setup.closed_loop().run(20, h, every=N)`` (one logged
   sample at each end), for each step ``h``;
2. the same right-hand side ``ClosedLoop.rhs`` through ``scipy.integrate.solve_ivp`` (RK45,
   rtol 1e-6, atol 1e-9);
3. python-control's ``input_output_response`` on a ``control.nlsys`` built from the same
   right-hand side (RK45, same tolerances).

How the amplitude clip is expressed.  refswarm projects ``u`` onto ``|u_i| <= u_max`` after
every full RK4 step (docs/ch02-saturation.md §3.4) and checks Theta_r there.  An adaptive solver has no post-step
hook, so (2) and (3) integrate ``z -> rhs(t, P(z))`` where ``P`` clips the ``u`` block of the
state: the dynamics always see the projected control (and Theorem 2.4.1 zeroes outward rates on
the boundary), the integrated ``u`` may sit outside the bound by the solver's local error, and
the final state is projected once, ``P(z(20))``, before it is compared.  The Theta_r
singularity check of ``post_step`` is not applied in (2) and (3) (it never fires on this run).
python-control has no post-step hook either, and it adds its own wrapper layers (inputs,
parameters, output evaluation at the requested times) around the same function.

Options: ``--suggestions`` adds solve_ivp at tighter tolerances (the cost of matching RK4's
accuracy) and the refswarm loop with the plant's cross product written out (suggestion 1 of the
report; the plant object is swapped in this script only).

Printed: wall time per simulated second, final-state difference (plant state x(20) and the full
114-entry closed-loop state) against solve_ivp, each solver against a tight reference (DOP853,
rtol 1e-11, atol 1e-12), and the speed ratios.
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

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from refswarm.missions.reproduce.ch2_setups import spacecraft  # noqa: E402

T_FINAL = 20.0


def projected_rhs(loop):
    """``rhs(t, P(z))``: ClosedLoop.rhs on the state with ``u`` clipped to the amplitude bound."""
    ctrl = loop.controller
    n = loop.n
    sl = ctrl.slices["u"]
    lo, hi = n + sl.start, n + sl.stop
    u_max = ctrl.limits.u_max

    def project(z: np.ndarray) -> np.ndarray:
        if np.any(np.abs(z[lo:hi]) > u_max):
            z = z.copy()
            z[lo:hi] = np.clip(z[lo:hi], -u_max, u_max)
        return z

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        return loop.rhs(t, project(z))

    return rhs, project


def timed(fn, repeat: int = 1):
    """Best wall time of ``repeat`` calls and the last result."""
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


class _ExplicitCrossSpacecraft:
    """Suggestion 1 only (--suggestions): the same plant with the cross product written out."""

    n_states = 3
    n_inputs = 3

    def __init__(self, plant) -> None:
        self.Ib = plant.Ib
        self.Ib_inv = plant.Ib_inv

    def derivative(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        y = self.Ib @ x
        c = np.array(
            [x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]]
        )
        return self.Ib_inv @ (u - c)


def run_refswarm(h: float, explicit_cross: bool = False):
    loop = spacecraft(saturated=True).closed_loop()
    if explicit_cross:
        loop.plant = _ExplicitCrossSpacecraft(loop.plant)
    every = int(round(T_FINAL / h))
    traj = loop.run(T_FINAL, h, every=every)
    return traj.x[-1].copy()


def run_solve_ivp(method="RK45", rtol=1e-6, atol=1e-9):
    loop = spacecraft(saturated=True).closed_loop()
    rhs, project = projected_rhs(loop)
    sol = solve_ivp(rhs, (0.0, T_FINAL), loop.z0, method=method, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return project(sol.y[:, -1].copy()), sol.nfev


def run_python_control(rtol=1e-6, atol=1e-9):
    import control

    loop = spacecraft(saturated=True).closed_loop()
    rhs, project = projected_rhs(loop)
    nz = loop.z0.size
    sys_ = control.nlsys(
        lambda t, z, u, params: rhs(t, z),
        lambda t, z, u, params: z[: loop.n],
        states=nz,
        inputs=0,
        outputs=loop.n,
        name="spacecraft_thm241",
    )
    resp = control.input_output_response(
        sys_,
        np.array([0.0, T_FINAL]),
        0.0,
        loop.z0,
        return_states=True,
        solve_ivp_method="RK45",
        solve_ivp_kwargs={"rtol": rtol, "atol": atol},
    )
    return project(np.asarray(resp.states)[:, -1].copy())


def profile_refswarm(h: float, top: int = 18) -> str:
    loop = spacecraft(saturated=True).closed_loop()
    prof = cProfile.Profile()
    prof.enable()
    loop.run(T_FINAL, h, every=int(round(T_FINAL / h)))
    prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(top)
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--steps", default="1e-3,2e-3,4e-3,5e-3,1e-2", help="RK4 steps, comma-separated"
    )
    ap.add_argument("--repeat", type=int, default=1, help="best of N wall times")
    ap.add_argument("--profile", action="store_true", help="cProfile the refswarm loop at 1e-3")
    ap.add_argument("--no-control", action="store_true", help="skip python-control")
    ap.add_argument(
        "--suggestions",
        action="store_true",
        help="also time suggestion 1 (plant cross product written out) and tighter solve_ivp",
    )
    args = ap.parse_args(argv)
    if os.environ.get("OPENBLAS_NUM_THREADS") != "1":
        print("warning: OPENBLAS_NUM_THREADS is not 1; tiny-matrix BLAS calls may be 10-30x slower")
    steps = [float(s) for s in args.steps.split(",") if s]
    n = 3

    t_ref, (z_ref, nfev_ref) = timed(lambda: run_solve_ivp("DOP853", 1e-11, 1e-12))
    t_ivp, (z_ivp, nfev_ivp) = timed(run_solve_ivp, args.repeat)
    per = t_ivp / T_FINAL
    print(f"Example 2.5.2, saturated (u_max 1, du_max 0.5), Theorem 2.4.1, {T_FINAL:g} s")
    print(f"closed-loop state size {z_ivp.size}; x(20) = {np.array2string(z_ivp[:n], precision=6)}")
    print(f"reference: DOP853 rtol 1e-11 atol 1e-12, {nfev_ref} rhs calls, {t_ref:.1f} s wall")
    print()
    hdr = f"{'method':<28}{'wall/sim-s':>11}{'rhs calls':>10}{'|dx| vs ivp':>12}{'|dz| vs ivp':>12}"
    hdr += f"{'|dx| vs ref':>12}{'|dz| vs ref':>12}{'speed vs ivp':>13}"
    print(hdr)
    print("-" * len(hdr))

    def row(name, wall, calls, z):
        dx = np.max(np.abs(z[:n] - z_ivp[:n]))
        dz = np.max(np.abs(z - z_ivp))
        dxref = np.max(np.abs(z[:n] - z_ref[:n]))
        dref = np.max(np.abs(z - z_ref))
        print(
            f"{name:<28}{wall / T_FINAL * 1e3:>9.1f}ms{calls:>10}{dx:>12.2e}{dz:>12.2e}"
            f"{dxref:>12.2e}{dref:>12.2e}{per / (wall / T_FINAL):>12.2f}x"
        )

    row("solve_ivp RK45 1e-6/1e-9", t_ivp, nfev_ivp, z_ivp)
    if args.suggestions:
        for rtol, atol in ((1e-7, 1e-10), (1e-8, 1e-11)):
            wall, (z, nfev) = timed(lambda r=rtol, a=atol: run_solve_ivp("RK45", r, a), args.repeat)
            row(f"solve_ivp RK45 {rtol:g}/{atol:g}", wall, nfev, z)
    for h in steps:
        wall, z = timed(lambda h=h: run_refswarm(h), args.repeat)
        row(f"refswarm RK4 h={h:g}", wall, 4 * int(round(T_FINAL / h)), z)
    if args.suggestions:
        wall, z = timed(lambda: run_refswarm(1e-3, explicit_cross=True), args.repeat)
        row("  same, explicit cross h=1e-3", wall, 80000, z)
    if not args.no_control:
        wall, z = timed(run_python_control, args.repeat)
        row("python-control nlsys RK45", wall, -1, z)
        print("(python-control: rhs calls not exposed; its import is already paid by the design)")
    print()
    print("goal: refswarm >= 10x faster than solve_ivp with final-state difference < 1e-4")
    if args.profile:
        print()
        print(profile_refswarm(1e-3))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
