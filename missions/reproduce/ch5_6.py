"""Chapters 5-6 reproductions: Figure 5.1 and Figures 6.1-6.10 (SQUID-2, spec ch04-06).

- ``ch5-internal-dynamics``: eigenvalues of the zero-dynamics Jacobian (5.26) against ``a``
  (corrected, AMB-10, and as printed), ``a_s`` for l = 1 and l = 0.5, and the nonlinear check
  AC-5.4.
- ``ch6-direct-circle`` / ``ch6-direct-octomorphic``: Algorithm A (Sec. 6.2) with SQUID-2, l = 1
  substituted for the unknown vehicle "[110]" (DECIDE-1), Lambda = -I2 (AMB-4), no saturation
  needed (DECIDE-14); the literal Lambda = I2 is run as the documented deviation (AC-A5).
- ``ch6-dsc-circle``: Algorithm B (Sec. 6.3), Lambda = diag(-1, 1), T = 0.1 I2, omega0 = 0.2,
  zeta = 0.9 (DECIDE-7, 11).  Figures 6.3-6.4 do NOT reproduce (docs/ch05-06-marine.md §7.2); the metrics hold the
  findings AC-B1..B3 and the open target AC-B4.
- ``ch6-indirect-circle`` / ``ch6-indirect-octomorphic``: Algorithm C (Sec. 6.4), l = 1,
  theta22(0) = +0.1 (AMB-20), per-component projection (DECIDE-9), |tau_i| <= 30 through the
  reference input (docs/ch05-06-marine.md §9.6), RK4 at h = 1 ms.  The eight also runs a = 0.3 (AC-C11, ``_b``
  columns) because a = 0.2 enters a saturated oscillation (docs/ch05-06-marine.md §9.5).

Figures plot y (East) horizontally and x (North) vertically, as the dissertation does.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from refswarm.agents.control.marine_direct import (
    Chapter5Law,
    DirectAdaptive,
    DscAdaptive,
    TrackingGains,
)
from refswarm.agents.control.marine_indirect import THETA2V_0, IndirectAdaptive, IndirectGains
from refswarm.agents.marine_loop import CirclePath, EightPath, MarineLoop
from refswarm.dynamics.integrate import Trajectory, simulate
from refswarm.dynamics.marine import (
    MarineVehicle,
    squid2,
    zero_dynamics,
    zero_dynamics_jacobian,
    zero_dynamics_jacobian_printed,
)
from refswarm.missions.reproduce.output import figure, write_csv, write_metrics
from refswarm.missions.reproduce.registry import Example

XR0_C_CIRCLE = (0.6 * math.sqrt(2.0), -0.6 * math.sqrt(2.0), 0.0, 0.0)


# --- setups (also used by the tests) --------------------------------------------------


def direct_loop(path: str = "circle", lam: float = -1.0, l: float = 1.0) -> MarineLoop:  # noqa: E741
    """Sec. 6.2 example: a = 2.25, G1 = G2 = I2, omega0 = 0.2, zeta = 0.9, x_r1(0) = [a, 0]."""
    a = 2.25
    des = CirclePath(speed=0.5) if path == "circle" else EightPath()
    ctl = DirectAdaptive(TrackingGains(a=a), lam=lam)
    return MarineLoop(MarineVehicle(squid2(l)), ctl, des, np.zeros(6), [a, 0.0, 0.0, 0.0])


def dsc_loop(a: float = 0.6, known: bool = False, T: float = 0.1, lam=(-1.0, 1.0)) -> MarineLoop:
    """Sec. 6.3 example (x_r1(0) = [0.6, 0] (6.31); [a, 0] for the known-parameter checks)."""
    p = squid2(1.0)
    ctl = DscAdaptive(
        TrackingGains(a=a), lam=lam, time_constants=(T, T), known=p if known else None
    )
    return MarineLoop(MarineVehicle(p), ctl, CirclePath(speed=1.0), np.zeros(6), [a, 0, 0, 0])


def indirect_loop(
    path: str = "circle",
    a: float = 0.2,
    l: float = 1.0,
    **gains,  # noqa: E741
) -> MarineLoop:
    """Sec. 6.4 example: circle from the centre with x_r1(0) = 0.6[sqrt2, -sqrt2], or the
    eight from eta(0) = [-1, 0, 0] with x_r1(0) = [0.2, 0]; ``gains`` override
    :class:`IndirectGains` (``tau_max``, ``projection``, ``variant``)."""
    theta2v_0 = gains.pop("theta2v_0", THETA2V_0)
    ctl = IndirectAdaptive(IndirectGains(a=a, **gains), theta2v_0=theta2v_0)
    veh = MarineVehicle(squid2(l))
    if path == "circle":
        return MarineLoop(veh, ctl, CirclePath(speed=1.0), np.zeros(6), XR0_C_CIRCLE)
    return MarineLoop(veh, ctl, EightPath(), np.array([-1.0, 0, 0, 0, 0, 0]), [0.2, 0, 0, 0])


def chapter5_loop(a: float = 0.3, placement: str = "6.4", l: float = 1.0) -> MarineLoop:  # noqa: E741
    """The known-parameter law (5.17) on the Sec. 6.4 circle (docs/ch05-06-marine.md §12.4)."""
    p = squid2(l)
    g = TrackingGains(a=a, g1=10.0, g2=0.1, omega0=0.7, zeta=1.2)
    return MarineLoop(
        MarineVehicle(p), Chapter5Law(g, p, placement), CirclePath(), np.zeros(6), XR0_C_CIRCLE
    )


_SETUPS = {
    "direct": direct_loop,
    "dsc": dsc_loop,
    "indirect": indirect_loop,
    "chapter5": chapter5_loop,
}

#: RK4 step of the Chapter 6 runs.  The spec used 1 ms for 6.4 (DECIDE-17); 2 ms gives the
#: same Sec. 6.4 circle to 4 digits (e_d, beta, tau at 60 s) and halves the cost.
H = 2e-3
#: Algorithm A: 4 ms reproduces the 2 ms run of the spec (DECIDE-17) to 1e-9 on the eight.
H_DIRECT = 4e-3


@functools.lru_cache(maxsize=64)
def _cached(setup: str, items: tuple, t_final: float, h: float, every: int) -> Trajectory:
    return _SETUPS[setup](**dict(items)).run(t_final, h, every)


def run_case(setup: str, t_final: float, h: float = H, every: int = 25, **kw) -> Trajectory:
    """Run (once per process) a named setup; the tests and the reproductions share the runs.

    The returned :class:`Trajectory` is shared: do not modify it.
    """
    return _cached(setup, tuple(sorted(kw.items())), float(t_final), float(h), int(every))


# --- outputs ---------------------------------------------------------------------------


def _columns(tr: Trajectory, suffix: str = "") -> dict[str, np.ndarray]:
    o = tr.outputs
    cols = {
        "t": tr.t,
        "x": tr.x[:, 0],
        "y": tr.x[:, 1],
        "psi": tr.x[:, 2],
        "u": tr.x[:, 3],
        "v": tr.x[:, 4],
        "r": tr.x[:, 5],
        "x_d": o["x_d"][:, 0],
        "y_d": o["y_d"][:, 0],
        "e_d": o["e_d"][:, 0],
        "beta": o["beta"][:, 0],
        "tau1": o["tau1"][:, 0],
        "tau2": o["tau2"][:, 0],
        "x_r": tr.x[:, 6],
        "y_r": tr.x[:, 7],
    }
    skip = {"x_d", "y_d", "e_d", "beta", "tau1", "tau2"}
    for k, v in o.items():
        if k not in skip:
            cols[k] = v[:, 0]
    return {k + suffix: v for k, v in cols.items()}


def _plot(out_dir: Path, tr: Trajectory, title: str, estimates: list[str], b=None, c=None) -> None:
    plt = figure()
    fig, ax = plt.subplots(2, 2, figsize=(11, 8.5))
    o = tr.outputs
    a0 = ax[0, 0]
    a0.plot(o["y_d"][:, 0], o["x_d"][:, 0], "k:", label="Desired")
    a0.plot(tr.x[:, 7], tr.x[:, 6], "g--", label="Reference")
    a0.plot(tr.x[:, 1], tr.x[:, 0], "b-", label="Real")
    idx = np.linspace(0, len(tr.t) - 1, 16).astype(int)
    a0.quiver(
        tr.x[idx, 1],
        tr.x[idx, 0],
        np.sin(tr.x[idx, 2]),
        np.cos(tr.x[idx, 2]),
        scale=25,
        width=0.004,
        color="b",
    )
    if b is not None:
        a0.plot(b.x[:, 1], b.x[:, 0], "m-", lw=0.8, label="Real (a = 0.3)")
    if c is not None:
        a0.plot(c.x[:, 1], c.x[:, 0], "c-", lw=0.8, label="Real (literal AMB-17)")
    a0.set_xlabel("Inertial frame y-axis [m]")
    a0.set_ylabel("Inertial frame x-axis [m]")
    a0.set_aspect("equal", adjustable="datalim")
    a0.legend(fontsize=8)
    a1 = ax[0, 1]
    a1.plot(tr.t, o["tau1"][:, 0], label="Surge force tau1 [N]")
    a1.plot(tr.t, o["tau2"][:, 0], label="Yaw moment tau2 [N m]")
    a1.set_xlabel("time [s]")
    a1.set_title("Control commands")
    a1.legend(fontsize=8)
    a2 = ax[1, 0]
    a2.plot(tr.t, o["e_d"][:, 0], label="e_d [m]")
    a2.plot(tr.t, o["beta"][:, 0], label="beta [rad]")
    a2.plot(tr.t, tr.x[:, 3], label="u [m/s]")
    a2.set_xlabel("time [s]")
    a2.legend(fontsize=8)
    a3 = ax[1, 1]
    for k in estimates:
        if k in o:
            a3.plot(tr.t, o[k][:, 0], label=k)
    a3.set_xlabel("time [s]")
    a3.set_title("Estimates")
    a3.legend(fontsize=7, ncol=2)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out_dir / "figure.png", dpi=90)
    plt.close(fig)


def _window(tr: Trajectory, t0: float, t1: float = math.inf) -> np.ndarray:
    return (tr.t >= t0 - 1e-9) & (tr.t <= t1 + 1e-9)


def _finished(tr: Trajectory) -> bool:
    return tr.diverged is None


# --- ch5-internal-dynamics -------------------------------------------------------------


def zero_dynamics_run(a: float, l: float = 1.0, t_final: float = 20.0) -> np.ndarray:  # noqa: E741
    """AC-5.4: integrate (5.21)-(5.22) with x_r2 = [1, 0] from (0.05, 0); returns the path."""
    p = squid2(l)
    xr2 = np.array([1.0, 0.0])
    tr = simulate(
        lambda t, s: zero_dynamics(p, a, s, xr2),
        [0.05, 0.0],
        t_final,
        2e-3,
        every=50,
        stop_on_divergence=True,
    )
    return tr.x


def eigen_table(l: float, grid: np.ndarray, printed: bool = False) -> np.ndarray:  # noqa: E741
    """Eigenvalues (sorted by real part) of the (5.26) Jacobian over ``grid``, shape (n, 2)."""
    p = squid2(l)
    jac = zero_dynamics_jacobian_printed if printed else zero_dynamics_jacobian
    out = np.empty((grid.size, 2), dtype=complex)
    for i, a in enumerate(grid):
        ev = np.linalg.eigvals(jac(p, float(a)))
        out[i] = ev[np.argsort(ev.real)]
    return out


def run_internal(out_dir: Path) -> dict:
    grid_all = np.round(np.arange(0.0, 0.5 + 1e-12, 2.5e-4), 6)
    cols: dict[str, np.ndarray] = {}
    metrics: dict = {}
    plt = figure()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    for j, l in enumerate((1.0, 0.5)):  # noqa: E741
        p = squid2(l)
        grid = grid_all[np.abs(grid_all - p.a_s) >= 1e-3]  # DECIDE-5
        ev = eigen_table(l, grid)
        evp = eigen_table(l, grid, printed=True)
        tag = "l1" if l == 1.0 else "l05"
        cols[f"a_{tag}"] = grid
        cols[f"re_lambda1_{tag}"] = ev[:, 0].real
        cols[f"re_lambda2_{tag}"] = ev[:, 1].real
        cols[f"im_lambda_{tag}"] = np.abs(ev[:, 0].imag)
        cols[f"re_lambda1_printed_{tag}"] = evp[:, 0].real
        cols[f"re_lambda2_printed_{tag}"] = evp[:, 1].real
        below = grid <= p.a_s - 0.005
        above = grid >= p.a_s + 0.005
        metrics[f"a_s_{tag}"] = p.a_s
        metrics[f"saddle_below_a_s_{tag}"] = bool(
            np.all(ev[below, 1].real > 0) and np.all(ev[below, 0].real < 0)
        )
        metrics[f"stable_above_a_s_{tag}"] = bool(np.all(ev[above, 1].real < 0))
        metrics[f"printed_positive_eig_above_a_s_{tag}"] = bool(np.all(evp[above, 1].real > 0))
        a_c = grid[above][np.argmax(np.abs(ev[above, 0].imag) > 0)]
        metrics[f"a_c_{tag}"] = float(a_c)
        axj = ax[j]
        axj.plot(grid[grid < p.a_s], ev[grid < p.a_s, 1].real, "r.", ms=2, label="Re lambda (max)")
        axj.plot(grid[grid < p.a_s], ev[grid < p.a_s, 0].real, "b.", ms=2, label="Re lambda (min)")
        axj.plot(grid[grid > p.a_s], ev[grid > p.a_s, 1].real, "r.", ms=2)
        axj.plot(grid[grid > p.a_s], ev[grid > p.a_s, 0].real, "b.", ms=2)
        axj.axvline(p.a_s, color="k", ls=":", label=f"a_s = {p.a_s:.4f}")
        axj.set_ylim(-60, 60)
        axj.set_xlabel("a [m]")
        axj.set_title(f"Zero-dynamics eigenvalues (5.26), corrected, l = {l:g}")
        axj.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "figure.png", dpi=90)
    plt.close(fig)
    z03 = zero_dynamics_run(0.3)
    z01 = zero_dynamics_run(0.1)
    metrics["ac54_a03_final"] = z03[-1]
    metrics["ac54_a01_max_abs_psi"] = float(np.nanmax(np.abs(z01[:, 0])))
    crit = {
        "AC-5.1": abs(metrics["a_s_l1"] - 0.19640) < 5e-5
        and abs(metrics["a_s_l05"] - 0.24040) < 5e-5,
        "AC-5.3_sign_pattern": all(
            metrics[k]
            for k in (
                "saddle_below_a_s_l1",
                "stable_above_a_s_l1",
                "saddle_below_a_s_l05",
                "stable_above_a_s_l05",
            )
        ),
        "AC-5.4": float(np.max(np.abs(z03[-1]))) < 1e-3 and metrics["ac54_a01_max_abs_psi"] > 1.0,
    }
    metrics["criteria"] = crit
    metrics["passed"] = all(crit.values())
    write_csv(out_dir / "trajectory.csv", cols)
    write_metrics(out_dir / "metrics.json", metrics)
    return metrics


# --- Chapter 6 runs ---------------------------------------------------------------------


def _common_metrics(tr: Trajectory) -> dict:
    o = tr.outputs
    return {
        "t_end": float(tr.t[-1]),
        "diverged": None if tr.diverged is None else str(tr.diverged),
        "e_d_final": float(o["e_d"][-1, 0]),
        "beta_final": float(o["beta"][-1, 0]),
        "u_min": float(tr.x[:, 3].min()),
        "tau1_range": [float(o["tau1"].min()), float(o["tau1"].max())],
        "tau2_range": [float(o["tau2"].min()), float(o["tau2"].max())],
    }


def _deviation(setup: str, t_final: float, h: float, **kw) -> dict:
    tr = run_case(setup, t_final, h, 10, **kw)
    out = {
        "diverged": tr.diverged is not None,
        "t_end": float(tr.t[-1]) if tr.diverged is None else float(tr.diverged.t),
        "detail": None if tr.diverged is None else str(tr.diverged),
    }
    if "lambda1" in tr.outputs:  # first sample with a non-negative eigenvalue of B_e Theta2
        bad = np.flatnonzero(
            (tr.outputs["lambda1"][:, 0] >= 0) | (tr.outputs["lambda2"][:, 0] >= 0)
        )
        out["t_eigenvalue_nonnegative"] = float(tr.t[bad[0]]) if bad.size else None
    return out


def run_direct(out_dir: Path, path: str) -> dict:
    h = H_DIRECT
    t_final = 120.0 if path == "circle" else 250.0
    tr = run_case("direct", t_final, h, 25, path=path)
    o = tr.outputs
    m = _common_metrics(tr)
    m["Theta_final"] = [float(o[f"Theta{i}"][-1, 0]) for i in range(1, 5)]
    m["vehicle_substitute"] = "SQUID-2, l = 1 (DECIDE-1: the [110] vehicle is unknown)"
    lit = _deviation("direct", 1.0, h, path=path, lam=1.0)
    m["literal_lambda_I2"] = lit
    ok = _finished(tr)
    bounded = bool(np.all(np.isfinite(tr.x)) and np.abs(tr.x[:, 10:]).max() < 1e4)
    if path == "circle":
        w = _window(tr, 100.0)
        crit = {
            "AC-A1": ok and abs(m["e_d_final"] - 2.25) < 0.05 and abs(m["beta_final"]) < 0.05,
            "AC-A2": ok and m["u_min"] >= -1e-9 and bool(np.all(np.abs(tr.x[w, 3] - 0.5) < 0.05)),
            "AC-A3": ok
            and 60 <= max(m["tau1_range"][1], m["tau2_range"][1]) <= 95
            and min(m["tau1_range"][0], m["tau2_range"][0]) >= -10,
            "AC-A4": ok and bounded,
            "AC-A5": lit["diverged"] and lit["t_end"] < 1.0,
        }
    else:
        w = _window(tr, 230.0)
        crit = {
            "AC-A6": ok
            and bool(np.all((o["e_d"][w, 0] >= 2.15) & (o["e_d"][w, 0] <= 2.30)))
            and float(np.abs(o["beta"][w, 0]).max()) < 0.06,
            "AC-A7": ok and m["u_min"] >= -1e-9,
            "AC-A8": ok
            and min(m["tau1_range"][0], m["tau2_range"][0]) >= -20
            and max(m["tau1_range"][1], m["tau2_range"][1]) <= 80,
            "AC-A5": lit["diverged"] and lit["t_end"] < 1.0,
        }
    m["criteria"] = crit
    m["passed"] = all(crit.values())
    write_csv(out_dir / "trajectory.csv", _columns(tr))
    _plot(
        out_dir,
        tr,
        f"Sec. 6.2 direct adaptive, {path} (Lambda = -I2, SQUID-2 l = 1)",
        ["Theta1", "Theta2", "Theta3", "Theta4"],
    )
    write_metrics(out_dir / "metrics.json", m)
    return m


def run_dsc(out_dir: Path) -> dict:
    h = H
    tr = run_case("dsc", 70.0, h, 25)
    m = _common_metrics(tr)
    o = tr.outputs
    known015 = run_case("dsc", 70.0, h, 25, a=0.15, known=True)
    ko = known015.outputs
    m["known_a015"] = _common_metrics(known015)
    m["known_a015"]["u_final"] = float(known015.x[-1, 3])
    m["known_a015"]["tau1_final"] = float(ko["tau1"][-1, 0])
    b3 = {}
    for T in (0.1, 1.0, 5.0):
        trk = run_case("dsc", 70.0, h, 25, a=0.6, known=True, T=T)
        ok = trk.diverged is None
        b3[f"T={T:g}"] = {
            "diverged": not ok,
            "e_d_err_final": abs(float(trk.outputs["e_d"][-1, 0]) - 0.6),
            "beta_final": float(trk.outputs["beta"][-1, 0]),
            "u_min": float(trk.x[:, 3].min()),
        }
    m["known_a06"] = b3
    m["literal_lambda_I2"] = _deviation("dsc", 1.0, h, lam=(1.0, 1.0))
    x0e2 = (
        float(o["e_d"][0, 0]),
        float(o["beta"][0, 0]),
        float(o["e21"][0, 0]),
        float(o["e22"][0, 0]),
        float(o["chi1"][0, 0]),
        float(o["chi2"][0, 0]),
    )
    crit = {
        "AC-B1": abs(x0e2[0] - 0.6) < 1e-12 and max(abs(v) for v in x0e2[1:]) < 1e-12,
        "AC-B2": known015.diverged is None
        and abs(ko["e_d"][-1, 0] - 0.15) < 1e-3
        and abs(ko["beta"][-1, 0]) < 1e-3
        and abs(known015.x[-1, 3] + 0.96) < 0.02
        and abs(ko["tau1"][-1, 0] + 16.6) < 0.3,
        "AC-B3": all(
            v["diverged"] or v["e_d_err_final"] > 0.05 or abs(v["beta_final"]) > 0.05
            for v in b3.values()
        ),
    }
    w = _window(tr, 50.0)
    b4 = (
        _finished(tr)
        and float(np.abs(o["e_d"][w, 0] - 0.6).max()) < 0.05
        and float(np.abs(o["beta"][w, 0]).max()) < 0.05
        and float(tr.x[w, 3].min()) > 0
        and max(abs(v) for v in m["tau1_range"] + m["tau2_range"]) <= 18
    )
    m["open_targets"] = {"AC-B4": bool(b4)}
    m["reproduced"] = bool(b4)
    m["criteria"] = crit
    m["passed"] = all(crit.values())
    write_csv(out_dir / "trajectory.csv", _columns(tr))
    _plot(
        out_dir,
        tr,
        "Sec. 6.3 DSC direct adaptive, circle (NOT reproduced, docs/ch05-06-marine.md §7.2)",
        ["Theta1", "Theta2", "Theta3", "Theta4", "chi1", "chi2"],
    )
    write_metrics(out_dir / "metrics.json", m)
    return m


C_EST = ["theta21", "theta22", "theta23", "lambda1", "lambda2"]


def run_indirect_circle(out_dir: Path) -> dict:
    h = H
    tr = run_case("indirect", 60.0, h, 25, path="circle")
    o = tr.outputs
    m = _common_metrics(tr)
    e2n = np.hypot(o["e2_hat1"][:, 0], o["e2_hat2"][:, 0])
    w20, w40 = _window(tr, 20.0), _window(tr, 40.0, 60.0)
    m["e2_hat0"] = [float(o["e2_hat1"][0, 0]), float(o["e2_hat2"][0, 0])]
    m["e_nu_final"] = float(o["e_nu"][-1, 0])
    m["lambda1_range"] = [float(o["lambda1"].min()), float(o["lambda1"].max())]
    m["lambda2_range"] = [float(o["lambda2"].min()), float(o["lambda2"].max())]
    m["tau_ss"] = [float(o["tau1"][w40, 0].mean()), float(o["tau2"][w40, 0].mean())]
    m["saturated_fraction"] = float(o["saturated"][:, 0].mean())
    dev = {
        "ball_projection": _deviation("indirect", 3.0, 1e-3, path="circle", projection="ball"),
        "no_projection": _deviation("indirect", 3.0, 1e-3, path="circle", projection="none"),
        "no_saturation": _deviation("indirect", 3.0, 1e-3, path="circle", tau_max=None),
    }
    m["deviations"] = dev
    ok = _finished(tr)
    crit = {
        "AC-C1": abs(o["e_d"][0, 0] - 1.2) < 1e-3
        and abs(o["beta"][0, 0] + math.pi / 4) < 1e-3
        and abs(m["e2_hat0"][0] - 6.728) < 1e-3
        and abs(m["e2_hat0"][1] + 12.728) < 1e-3,
        "AC-C2": ok
        and float(np.abs(o["e_d"][w20, 0] - 0.2).max()) < 0.02
        and float(np.abs(o["beta"][w20, 0]).max()) < 0.02
        and float(e2n[w20].max()) < 0.05
        and abs(m["e_d_final"] - 0.2) < 1e-3
        and abs(m["beta_final"]) < 1e-3
        and float(e2n[-1]) < 1e-2
        and m["e_nu_final"] < 1e-2,
        "AC-C3": ok
        and m["lambda1_range"][1] < 0
        and m["lambda2_range"][1] < 0
        and min(float(o[k].min()) for k in ("theta21", "theta22", "theta23")) >= 1e-3 - 1e-9,
        "AC-C4": ok and float(tr.x[_window(tr, 10.0), 3].min()) > 0.8,
        "AC-C5": ok
        and bool(np.all((o["tau1"][w40, 0] >= 15.3) & (o["tau1"][w40, 0] <= 16.3)))
        and bool(np.all((np.abs(o["tau2"][w40, 0]) >= 3.0) & (np.abs(o["tau2"][w40, 0]) <= 3.6)))
        and bool(np.all(np.abs(tr.x[w40, 3] - 1.0) <= 0.05))
        and bool(np.all((np.abs(tr.x[w40, 5]) >= 0.095) & (np.abs(tr.x[w40, 5]) <= 0.105))),
        "AC-C7": ok and max(abs(v) for v in m["tau1_range"] + m["tau2_range"]) <= 30 + 1e-9,
        "AC-C8": all(d["diverged"] for d in dev.values()),
    }
    m["criteria"] = crit
    m["passed"] = all(crit.values())
    write_csv(out_dir / "trajectory.csv", _columns(tr))
    _plot(out_dir, tr, "Sec. 6.4 indirect adaptive, circle (a = 0.2, l = 1, |tau| <= 30)", C_EST)
    write_metrics(out_dir / "metrics.json", m)
    return m


def run_indirect_eight(out_dir: Path) -> dict:
    h = H
    tr = run_case("indirect", 60.0, h, 25, path="eight", a=0.2)
    b = run_case("indirect", 60.0, h, 25, path="eight", a=0.3, tau_max=(35.0, 15.0))
    lit = run_case("indirect", 60.0, h, 25, path="eight", a=0.2, variant="literal")
    o, ob = tr.outputs, b.outputs
    m = _common_metrics(tr)
    m["a_0.3"] = _common_metrics(b)
    w = _window(tr, 40.0, 60.0)
    m["a02_window"] = {
        "e_d_err_max": float(np.abs(o["e_d"][w, 0] - 0.2).max()),
        "beta_abs_max": float(np.abs(o["beta"][w, 0]).max()),
        "u_min": float(tr.x[w, 3].min()),
        "r_abs_max": float(np.abs(tr.x[:, 5]).max()),
        "saturated_fraction": float(o["saturated"][w, 0].mean()),
    }
    ok, okb = _finished(tr), _finished(b)
    c10 = (
        ok
        and m["a02_window"]["e_d_err_max"] < 0.02
        and m["a02_window"]["beta_abs_max"] < 0.1
        and m["a02_window"]["u_min"] > 0
    )
    ol = lit.outputs
    m["literal_variant_a02_window"] = {
        "e_d_err_max": float(np.abs(ol["e_d"][w, 0] - 0.2).max()),
        "beta_abs_max": float(np.abs(ol["beta"][w, 0]).max()),
        "u_min": float(lit.x[w, 3].min()),
        "u_min_all": float(lit.x[:, 3].min()),
        "saturated_fraction": float(ol["saturated"][w, 0].mean()),
    }
    lw = m["literal_variant_a02_window"]
    c10_lit = (
        _finished(lit)
        and lw["e_d_err_max"] < 0.02
        and lw["beta_abs_max"] < 0.1
        and lw["u_min"] > 0
        and max(float(np.abs(ol["tau1"]).max()), float(np.abs(ol["tau2"]).max())) <= 30 + 1e-9
    )
    crit = {
        "AC-C9": abs(o["e2_hat1"][0, 0] - 12.0) < 1e-9 and abs(o["e2_hat2"][0, 0]) < 1e-9,
        "AC-C11": okb
        and float(np.abs(ob["e_d"][w, 0] - 0.3).max()) < 0.005
        and float(np.abs(ob["beta"][w, 0]).max()) < 0.01
        and float(b.x[:, 3].min()) >= -1e-9
        and -15 <= m["a_0.3"]["tau1_range"][0]
        and m["a_0.3"]["tau1_range"][1] <= 35
        and max(abs(v) for v in m["a_0.3"]["tau2_range"]) <= 15,
        "saturated_oscillation_a02": ok
        and m["a02_window"]["u_min"] < 0
        and m["a02_window"]["r_abs_max"] > 1.0,
    }
    # AC-C10 fails with the exact reading of the lost hats (AMB-17) but holds with the literal
    # one (r S phi0(nu_hat), phi2 along phi0(nu_hat)), found while trying the open target.
    m["open_targets"] = {"AC-C10": bool(c10), "AC-C10_literal_variant": bool(c10_lit)}
    m["criteria"] = crit
    m["passed"] = all(crit.values())
    cols = _columns(tr)
    cols.update(_columns(b, "_b"))
    cols.update(_columns(lit, "_c"))
    write_csv(out_dir / "trajectory.csv", cols)
    _plot(
        out_dir,
        tr,
        "Sec. 6.4 indirect adaptive, figure-eight (a = 0.2; a = 0.3 in magenta)",
        C_EST,
        b=b,
    )
    write_metrics(out_dir / "metrics.json", m)
    return m


EXAMPLES = {
    "ch5-internal-dynamics": Example(run_internal, "Figure 5.1: zero-dynamics eigenvalues vs a"),
    "ch6-direct-circle": Example(
        lambda d: run_direct(d, "circle"), "Figure 6.1: direct adaptive (6.2), circle"
    ),
    "ch6-direct-octomorphic": Example(
        lambda d: run_direct(d, "eight"), "Figure 6.2: direct adaptive (6.2), figure-eight"
    ),
    "ch6-dsc-circle": Example(run_dsc, "Figures 6.3-6.4: DSC adaptive (6.3), circle (open)"),
    "ch6-indirect-circle": Example(
        run_indirect_circle, "Figures 6.5-6.8: indirect adaptive (6.4), circle"
    ),
    "ch6-indirect-octomorphic": Example(
        run_indirect_eight, "Figures 6.9-6.10: indirect adaptive (6.4), figure-eight"
    ),
}
