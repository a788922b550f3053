"""The two Chapter 2 examples the spec's prototype could not reproduce (issue 2, item 8).

* Figure 2.6, Example 2.5.1 case E (u_max = 0.53, du_max = 2, 45 s): "close agreement" of x
  with x_d "as made possible by the saturation constraint".
* Figure 2.8, Example 2.5.2 saturated (u_max = 1, du_max = 0.5, 20 s): regulation, target
  ||x(20)||_inf <= 0.05 (docs/ch02-saturation.md §6.4).

Usage (from the repository root; one simulation process at a time)::

    OPENBLAS_NUM_THREADS=1 python benchmarks/ch2_open_reproductions.py            # finalists
    OPENBLAS_NUM_THREADS=1 python benchmarks/ch2_open_reproductions.py --search   # + screens

The default mode re-runs the finalists through the real closed loop
(``refswarm.missions.reproduce.ch2_setups``, RK4, h = 1e-3) and prints their table.  ``--search``
first re-runs every screening stage with the batched copy of the loop in ``ch2_batch.py``
(h = 2e-3, seeded), writes every configuration and its outcome to
``benchmarks/results/ch2_open_search.csv`` and prints a per-stage summary.  The findings are
summarised in ``benchmarks/results/ch2_open_findings.md``.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from refswarm.agents.control.compensator import AdaptiveCompensator, CompensatorInitial  # noqa: E402
from refswarm.dynamics.spacecraft import Spacecraft  # noqa: E402
from refswarm.missions.reproduce import ch2_setups as S  # noqa: E402

W = np.pi / 5.0  # z_d = sin(W t)
RESULTS = Path(__file__).resolve().parent / "results"


# ------------------------------------------------------------------------------ metrics
def lienard_metrics(t: np.ndarray, X: np.ndarray, xr1: np.ndarray, u: np.ndarray) -> dict:
    """Case E outcome over the last periods: errors to x_d and to x_r1, orbit shape.

    emax1/emax2: max |x_i - x_d,i| over [35, 45] s; rms1: RMS of x1 - x_d1 over [25, 45] s;
    x2max: max |x2| over [25, 45] s; lag_deg/amp: phase lag and amplitude ratio of the
    fundamental (period 10 s) of x1 against x_d1 over [25, 45] s; period: mean spacing of the
    upward zero crossings of x1 over [15, 45] s; e_ref: max |x - x_r1| over [40, 45] s;
    sat_frac: fraction of [25, 45] s with |u| on the bound.
    """
    x1, x2 = X[:, 0], X[:, 1]
    xd1, xd2 = np.sin(W * t), W * np.cos(W * t)
    w1, w2 = t >= 25 - 1e-9, t >= 35 - 1e-9
    d = {
        "emax1": np.abs(x1 - xd1)[w2].max(),
        "emax2": np.abs(x2 - xd2)[w2].max(),
        "rms1": float(np.sqrt(np.mean((x1 - xd1)[w1] ** 2))),
        "x2max": np.abs(x2[w1]).max(),
        "e_ref": np.abs(X[:, :2] - xr1)[t >= 40 - 1e-9].max(),
    }
    tt = t[w1]
    z = np.exp(-1j * W * tt)
    a = 2 * np.trapezoid(x1[w1] * z, tt) / (tt[-1] - tt[0])
    ad = 2 * np.trapezoid(xd1[w1] * z, tt) / (tt[-1] - tt[0])
    d["amp"] = abs(a) / abs(ad)
    d["lag_deg"] = float(np.degrees(np.angle(ad / a)))
    m = t >= 15
    xs, ts = x1[m], t[m]
    idx = np.where((xs[:-1] < 0) & (xs[1:] >= 0))[0]
    d["period"] = float(np.mean(np.diff(ts[idx]))) if len(idx) >= 2 else float("nan")
    d["sat_frac"] = float(np.mean(np.abs(u[w1]) >= 0.53 - 1e-9))
    return {k: float(v) for k, v in d.items()}


def spacecraft_metrics(t: np.ndarray, X: np.ndarray) -> dict:
    """Regulation outcome: ||x(20)||_inf, max over [20, end], extremes against the Fig. 2.8 ticks."""
    x = X[:, :3]
    i20 = int(np.argmin(np.abs(t - 20.0)))
    d = {
        "x20": np.abs(x[i20]).max(),
        "x15": np.abs(x[(t >= 15 - 1e-9) & (t <= 20 + 1e-9)]).max(),
        "xmax": np.abs(x[: i20 + 1]).max(),
        "x1min": x[: i20 + 1, 0].min(),
        "x3min": x[: i20 + 1, 2].min(),
    }
    if t[-1] > 20 + 1e-9:
        d["after20"] = np.abs(x[i20:]).max()
    return {k: float(v) for k, v in d.items()}


# ------------------------------------------------------------------------------ finalists
def _lienard_true_initial(theta2: float = -1.6) -> dict:
    """Initial estimates equal to the true Theta* of docs/ch02-saturation.md §4.1 (a diagnostic, not printed data)."""
    Th = np.array([-4.0 + 1.0, theta2 - 2.0, 1.0, 2.0]) / 3.0
    T2 = np.zeros((2, 5))
    T2[1] = 3.0 * np.concatenate([-Th, [1.0]])
    return dict(
        Theta1=np.concatenate([Th, [4.0 / 3.0, 0.0, 3.0]])[None, :],
        Theta_r=np.array([[4.0 / 3.0]]),
        Theta2=T2,
        Theta3=np.array([[0.0, 3.0]]),
    )


def lienard_setup(
    gains: dict,
    *,
    theta_ref=(-4.0, -1.6),
    variant: str = "V1",
    h: float = 1e-3,
    horizon: float = 45.0,
    overrides: dict | None = None,
    x0=None,
):
    """Case E through the real setup, with optional initial-state overrides."""
    s = S.lienard("E", gains=gains, theta_ref=theta_ref, h=h, horizon=horizon)
    ctrl = s.controller
    if variant != "V1" or overrides:
        ini = CompensatorInitial(
            xr1=np.zeros(2),
            xr2=np.zeros(1),
            u=np.zeros(1),
            Theta1=np.array([[-1.0, -1.0, 0.0, 1.0, 1.0, 0.0, 4.0]]),
            Theta_r=np.array([[2.0]]),
            Theta2=np.array([[0.0] * 5, [3.0, 3.0, -1.0, -1.0, 3.0]]),
            Theta3=np.array([[0.0, 4.0]]),
        )
        ini = replace(ini, **(overrides or {}))
        ctrl = AdaptiveCompensator(ctrl.design, ini, ctrl.limits, variant=variant)
    s = replace(s, controller=ctrl)
    if x0 is not None:
        s = replace(s, x0=np.asarray(x0, float))
    return s


def run_lienard(setup) -> dict:
    tr = setup.closed_loop().run(setup.horizon, setup.h, every=10, stop_on_divergence=True)
    if tr.diverged is not None:
        return {"failed_at": tr.diverged.t}
    sl = setup.controller.slices
    xr1 = tr.x[:, 2 + sl["xr1"].start : 2 + sl["xr1"].stop]
    return lienard_metrics(tr.t, tr.x[:, :2], xr1, tr.outputs["u"][:, 0])


def run_spacecraft(setup) -> dict:
    try:
        tr = setup.closed_loop().run(setup.horizon, setup.h, every=10, stop_on_divergence=True)
    except RuntimeError as exc:  # ThetaRSingular
        return {"failed_at": str(exc)[:40]}
    if tr.diverged is not None:
        return {"failed_at": tr.diverged.t}
    return spacecraft_metrics(tr.t, tr.x[:, :3])


#: Case E gain sets (k_lambda, T_r, Gamma_1 = Gamma_r = Gamma_2 = Gamma_3 unless split, K_u).
E_PROPOSED = dict(k_lambda=1.0, Tr=1.0, Gamma=10.0, Ku=10.0)  # docs/ch02-saturation.md §4.1
E_BEST_RMS = dict(  # best of the T_r in [2, 20] random screen (stage E5), rounded
    k_lambda=27.0, Tr=2.3, Gamma1=0.6, Gamma_r=0.04, Gamma2=0.008, Gamma3=2.0, Ku=6.0
)
E_LOCKED = dict(k_lambda=10.0, Tr=10.0, Gamma=0.01, Ku=10.0)  # period-10-s lock, stage E4
#: Spacecraft (S) gain sets.
S_PROPOSED = dict(S.SPACECRAFT_GAINS)  # docs/ch02-saturation.md §4.2: Gamma1 = 10 I, others I
S_ALL_I = dict(k_lambda=1.0, Tr=1.0, Gamma1=1.0, Gamma_r=1.0, Gamma2=1.0, Gamma3=1.0, Ku=1.0)
S_G1_SMALL = dict(S_ALL_I, Gamma1=0.1)  # only Gamma1 changed from "every gain I"
S_BEST = dict(  # best of the focused random screen (stage S5), rounded
    k_lambda=1.5, Tr=0.47, Gamma1=0.012, Gamma_r=0.067, Gamma2=1.1, Gamma3=1.7, Ku=0.22
)


def finalists() -> list[tuple[str, str, object]]:
    """(name, example, zero-argument factory of the Setup) of every finalist."""
    on_xd = dict(xr1=np.array([0.0, W]), xr2=np.array([1.6 * W / 4.0]), u=np.array([-2 * W / 3]))
    true_sc = S.spacecraft_true(Spacecraft())
    true_sc_ini = dict(
        Theta1=true_sc.Theta1, Theta_r=true_sc.Theta_r, Theta2=true_sc.Theta2, Theta3=true_sc.Theta3
    )
    return [
        ("E proposed gains", "E", lambda: lienard_setup(E_PROPOSED)),
        (
            "E proposed, theta_ref -1.68",
            "E",
            lambda: lienard_setup(E_PROPOSED, theta_ref=(-4, -1.68)),
        ),
        ("E proposed, V3", "E", lambda: lienard_setup(E_PROPOSED, variant="V3")),
        ("E best RMS (T_r 2.3)", "E", lambda: lienard_setup(E_BEST_RMS)),
        ("E locked (T_r 10)", "E", lambda: lienard_setup(E_LOCKED)),
        (
            "E true Theta0, printed x0",
            "E",
            lambda: lienard_setup(
                dict(E_PROPOSED, Tr=0.1, Gamma=1e-3), overrides=_lienard_true_initial()
            ),
        ),
        (
            "E true Theta0, start on x_d",
            "E",
            lambda: lienard_setup(
                dict(E_PROPOSED, Tr=0.1, Gamma=1e-3),
                overrides=dict(_lienard_true_initial(), **on_xd),
                x0=[0.0, W],
            ),
        ),
        ("S proposed gains", "S", lambda: S.spacecraft(True, gains=S_PROPOSED, horizon=30.0)),
        ("S every gain I", "S", lambda: S.spacecraft(True, gains=S_ALL_I, horizon=30.0)),
        ("S Gamma1 0.1, others I", "S", lambda: S.spacecraft(True, gains=S_G1_SMALL, horizon=30.0)),
        (
            "S Gamma1 0.1, u(0)=u_d(0)",
            "S",
            lambda: S.spacecraft(
                True,
                gains=S_G1_SMALL,
                horizon=30.0,
                initial_overrides=dict(u=np.array([0.4, 0.2, -0.2])),
            ),
        ),
        ("S best screen", "S", lambda: S.spacecraft(True, gains=S_BEST, horizon=30.0)),
        (
            "S Gamma1 0.1, V3",
            "S",
            lambda: S.spacecraft(True, gains=S_G1_SMALL, horizon=30.0, variant="V3"),
        ),
        (
            "S true Theta0, proposed",
            "S",
            lambda: S.spacecraft(
                True, gains=S_PROPOSED, horizon=30.0, initial_overrides=true_sc_ini
            ),
        ),
    ]


def ideal_saturated_tracking(kp: float, kd: float, x0, h: float = 1e-3, T: float = 45.0) -> dict:
    """Known-model saturated feedback linearisation of the case-E plant (a yardstick).

    ``u_c = (z_d'' + kp (x_d1 - x1) + kd (x_d2 - x2) - f_2(x)) / b`` through an actuator with
    the same limits: ``du = sat_2(20 (sat_0.53(u_c) - u))``.  Not a dissertation algorithm.
    """

    def f(x, u):
        return np.array([x[1], -x[0] - np.tanh(x[0]) - 2 * (x[0] ** 4 - 1) * x[1] + 3 * u])

    x, u = np.array(x0, float), 0.0
    ts, xs = [], []
    for k in range(int(round(T / h))):
        t = k * h
        v = -W * W * np.sin(W * t) + kp * (np.sin(W * t) - x[0]) + kd * (W * np.cos(W * t) - x[1])
        uc = (v + x[0] + np.tanh(x[0]) + 2 * (x[0] ** 4 - 1) * x[1]) / 3.0
        du = float(np.clip(20.0 * (np.clip(uc, -0.53, 0.53) - u), -2.0, 2.0))
        k1 = f(x, u)
        k2 = f(x + h / 2 * k1, u + h / 2 * du)
        k3 = f(x + h / 2 * k2, u + h / 2 * du)
        k4 = f(x + h * k3, u + h * du)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        u = float(np.clip(u + h * du, -0.53, 0.53))
        if k % 10 == 0:
            ts.append(t)
            xs.append(x.copy())
    t, X = np.array(ts), np.array(xs)
    w = t >= 35
    return {
        "emax1": float(np.abs(X[w, 0] - np.sin(W * t[w])).max()),
        "x2max": float(np.abs(X[t >= 25, 1]).max()),
    }


def run_finalists(h: float = 1e-3) -> list[dict]:
    rows = []
    for name, ex, factory in finalists():
        setup = replace(factory(), h=h)
        t0 = time.time()
        res = run_lienard(setup) if ex == "E" else run_spacecraft(setup)
        res = {"name": name, "h": h, "wall_s": round(time.time() - t0, 1), **res}
        rows.append(res)
        print(_fmt(res), flush=True)
    return rows


def _fmt(row: dict) -> str:
    return "  ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items())


def print_table(rows: list[dict]) -> None:
    e_cols = ["emax1", "emax2", "rms1", "x2max", "lag_deg", "amp", "period", "e_ref"]
    s_cols = ["x20", "x15", "after20", "xmax", "x1min", "x3min"]
    for title, cols, pick in (("Fig. 2.6, case E", e_cols, "E "), ("Fig. 2.8, (S)", s_cols, "S ")):
        print(f"\n### {title} (real closed loop, RK4, h = {rows[0]['h']:g})\n")
        print("| run | " + " | ".join(cols) + " |")
        print("|---|" + "---|" * len(cols))
        for r in rows:
            if not r["name"].startswith(pick):
                continue
            if "failed_at" in r:
                print(f"| {r['name']} | failed: {r['failed_at']} |")
                continue
            print(
                f"| {r['name']} | "
                + " | ".join(f"{r.get(c, float('nan')):.3g}" for c in cols)
                + " |"
            )


# ------------------------------------------------------------------------------ screens
def _lu(rng, a, b):
    return float(np.exp(rng.uniform(np.log(a), np.log(b))))


def search_stages() -> list[tuple[str, str, list[dict], float]]:
    """(stage, example, configurations, horizon) of every screening stage, seeded."""
    ti = _lienard_true_initial(-1.6)
    true_e = dict(
        T1_0=ti["Theta1"].ravel().tolist(),
        T2_0=ti["Theta2"].ravel().tolist(),
        T3_0=ti["Theta3"].ravel().tolist(),
        thr0=float(ti["Theta_r"][0, 0]),
    )
    rng = np.random.default_rng(1)
    stages = []
    e1 = [
        dict(
            g1=_lu(rng, 0.05, 100),
            gr=_lu(rng, 0.05, 100),
            g2=_lu(rng, 0.05, 100),
            g3=_lu(rng, 0.05, 100),
            ku=_lu(rng, 0.3, 100),
            Tr=_lu(rng, 0.05, 5),
            kl=_lu(rng, 0.1, 10),
            theta2=[-1.6, -1.68][i % 2],
        )
        for i in range(256)
    ]
    stages.append(("E1 random, all gains log-uniform", "E", e1, 45.0))
    e2 = [
        dict(Tr=Tr, g1=g, gr=g, g2=g, g3=g, ku=ku, kl=kl, theta2=th)
        for Tr, g, ku, kl, th in itertools.product(
            (0.02, 0.05, 0.1, 0.2, 0.5),
            (0.01, 0.1, 1, 10, 100),
            (1, 10, 100),
            (0.1, 1, 10),
            (-1.6, -1.68),
        )
    ]
    stages.append(("E2 grid, small T_r", "E", e2, 45.0))
    e3 = [
        dict(Tr=Tr, kl=kl, g1=1e-3, gr=1e-3, g2=1e-3, g3=1e-3, ku=ku, **true_e)
        for Tr, kl, ku in itertools.product(
            (0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5), (0.1, 1, 10), (1, 10, 100)
        )
    ]
    e3 += [dict(c, xr1_0=[1.0, 1.0]) for c in e3 if c["kl"] == 1 and c["Tr"] in (0.1, 1)]
    stages.append(("E3 true Theta0 (Gamma 1e-3), printed x0", "E", e3, 45.0))
    on_xd = dict(x0=[0.0, W], xr1_0=[0.0, W], xr2_0=1.6 * W / 4, u0=-2 * W / 3)
    e3b = [
        dict(g1=g, gr=g, g2=g, g3=g, ku=ku, Tr=Tr, **on_xd, **(true_e if est else {}))
        for est, g, Tr, ku in itertools.product(
            (True, False), (1e-3, 10.0), (0.1, 1.0), (1.0, 10.0)
        )
    ]
    stages.append(("E3b start on x_d (true / printed Theta0)", "E", e3b, 45.0))
    e4 = [
        dict(Tr=Tr, g1=g, gr=g, g2=g, g3=g, ku=ku, kl=kl, theta2=th)
        for Tr, g, ku, kl, th in itertools.product(
            (3, 4, 5, 7, 10), (0.01, 0.1, 1, 10), (1, 10, 100), (0.1, 1, 10), (-1.6, -1.68)
        )
    ]
    stages.append(("E4 grid, large T_r", "E", e4, 45.0))
    rng = np.random.default_rng(2)
    e5 = [
        dict(
            g1=_lu(rng, 0.003, 3),
            gr=_lu(rng, 0.003, 3),
            g2=_lu(rng, 0.003, 3),
            g3=_lu(rng, 0.003, 3),
            ku=_lu(rng, 0.3, 100),
            Tr=_lu(rng, 2, 20),
            kl=_lu(rng, 1, 30),
            theta2=[-1.6, -1.68][i % 2],
        )
        for i in range(256)
    ]
    stages.append(("E5 random, T_r in [2, 20]", "E", e5, 45.0))
    e6 = [
        dict(Tr=Tr, g1=g, gr=g, g2=g, g3=g, ku=ku, amp_feedback=False)
        for Tr, g, ku in itertools.product((0.1, 1.0), (0.1, 1, 10), (1, 10))
    ]
    stages.append(("E6 amplitude bound not fed back into r", "E", e6, 45.0))
    e7 = [
        dict(Tr=Tr, g1=g, gr=g, g2=g, g3=g, ku=ku, rd_mode="prefilter")
        for Tr, g, ku in itertools.product((0.1, 0.5, 1.0, 2.0), (0.1, 1, 10), (1, 10))
    ]
    stages.append(("E7 r_d = z_d (prefilter reading, rejected by the spec)", "E", e7, 45.0))
    # basin of the small orbit: true Theta0, T_r = 0.1; the plant start moves from x_d(0)
    # towards the printed [1, 1] (fraction sp, u(0) from u_d to 0), the reference start is on
    # x_d (sr = 0) or at the printed zero (sr = 1)
    xd0, p0 = np.array([0.0, W]), np.array([1.0, 1.0])
    e8 = [
        dict(
            Tr=0.1,
            g1=1e-3,
            gr=1e-3,
            g2=1e-3,
            g3=1e-3,
            ku=10,
            **true_e,
            sp=sp,
            sr=sr,
            x0=(xd0 + sp * (p0 - xd0)).tolist(),
            xr1_0=(xd0 * (1 - sr)).tolist(),
            xr2_0=1.6 * W / 4 * (1 - sr),
            u0=-2 * W / 3 * (1 - sp),
        )
        for sp, sr in itertools.product((0, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8, 1.0), (0.0, 1.0))
    ]
    e9 = [dict(Tr=1.0, limits=(2.0, 0.53)), dict(Tr=0.1, limits=(2.0, 0.53))]
    e9 += [dict(Tr=1.0, g1=1, gr=1, g2=1, g3=1, ku=1, limits=(2.0, 0.53))]
    stages.append(("E9 limits swapped (u_max 2, du_max 0.53; contradicts the text)", "E", e9, 45.0))
    stages.append(
        ("E8 basin: true Theta0, start between x_d(0) and the printed data", "E", e8, 45.0)
    )
    # spacecraft
    x0 = [0.4, 0.2, -0.2]
    true_sc = S.spacecraft_true(Spacecraft())
    true_s = dict(
        T1_0=true_sc.Theta1, T2_0=true_sc.Theta2, T3_0=true_sc.Theta3, thr0=true_sc.Theta_r
    )
    rng = np.random.default_rng(3)
    s1 = []
    for i in range(512):
        c = dict(
            g1=_lu(rng, 0.1, 1000),
            gr=_lu(rng, 0.01, 100),
            g2=_lu(rng, 0.01, 100),
            g3=_lu(rng, 0.01, 100),
            ku=_lu(rng, 0.1, 100),
            Tr=_lu(rng, 0.05, 10),
            kl=_lu(rng, 0.1, 10),
        )
        c["u0"] = [0.0, 0.0, 0.0] if i % 2 == 0 else x0
        s1.append(c)
    stages.append(("S1 random, all gains log-uniform, u(0) in {0, u_d(0)}", "S", s1, 20.0))
    s2 = [
        dict(Tr=Tr, ku=ku, kl=kl, g1=1e-4, gr=1e-4, g2=1e-4, g3=1e-4, **true_s)
        for Tr, ku, kl in itertools.product((0.1, 0.3, 1, 3, 10), (1, 10), (0.1, 1, 10))
    ]
    stages.append(("S2 true Theta0 (Gamma 1e-4)", "S", s2, 30.0))
    s3 = [
        dict(g1=g1, gr=gr, g2=g2, g3=g3, ku=ku, Tr=Tr, kl=1.0)
        for g1, gr, g2, g3, ku, Tr in itertools.product(
            (0.1, 0.3, 1), (0.03, 0.3), (0.1, 1, 10), (0.3, 3, 30), (0.3, 1, 3, 10), (0.1, 1, 5)
        )
    ]
    s3 += [
        dict(g1=1, gr=1, g2=1, g3=1, ku=1, Tr=1, kl=1),
        dict(g1=10, gr=1, g2=1, g3=1, ku=1, Tr=1, kl=1),
    ]
    stages.append(("S3 grid, small Gamma1", "S", s3, 30.0))
    rng = np.random.default_rng(4)
    bases = {
        "A": dict(g1=0.1, gr=0.03, g2=1, g3=30, ku=0.3, Tr=0.1, kl=1.0),
        "B": dict(g1=0.1, gr=0.03, g2=1, g3=3, ku=1, Tr=1, kl=1.0),
        "C": dict(g1=0.1, gr=1, g2=1, g3=1, ku=1, Tr=1, kl=1.0),
    }
    s4 = []
    for name, b in bases.items():
        s4 += [
            dict(b, base=name),
            dict(b, base=name, u0=x0),
            dict(b, base=name, xr2_0=[-0.2, 0.2, 4.4]),
        ]
        for _ in range(100):
            s4.append(
                {
                    k: (v * float(np.exp(rng.uniform(-np.log(2), np.log(2)))) if k != "base" else v)
                    for k, v in dict(b, base=name + "-cloud").items()
                }
            )
    stages.append(("S4 factor-2 clouds around A, B, C", "S", s4, 30.0))
    rng = np.random.default_rng(5)
    s5 = [
        dict(
            g1=_lu(rng, 0.01, 0.5),
            gr=_lu(rng, 0.003, 1),
            g2=_lu(rng, 0.1, 10),
            g3=_lu(rng, 1, 300),
            ku=_lu(rng, 0.03, 1),
            Tr=_lu(rng, 0.02, 0.5),
            kl=_lu(rng, 0.3, 3),
        )
        for _ in range(256)
    ]
    stages.append(("S5 focused random", "S", s5, 30.0))
    return stages


def run_search(h: float = 2e-3, stages: list[str] | None = None) -> None:
    """Screen every stage (or those whose id is in ``stages``) and write the CSV."""
    import ch2_batch as CB  # noqa: PLC0415

    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / ("ch2_open_search.csv" if not stages else "ch2_open_search_partial.csv")
    keys = [
        "stage",
        "example",
        "g1",
        "gr",
        "g2",
        "g3",
        "ku",
        "Tr",
        "kl",
        "theta2",
        "extra",
        "failed_at",
    ]
    keys += ["emax1", "emax2", "rms1", "x2max", "lag_deg", "amp", "period", "e_ref", "sat_frac"]
    keys += ["x20", "x15", "after20", "xmax", "x1min", "x3min"]
    with out.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        wr.writeheader()
        for stage, ex, cfgs, horizon in search_stages():
            if stages and stage.split()[0] not in stages:
                continue
            t0 = time.time()
            summary = []
            for k in range(0, len(cfgs), 330):
                part = cfgs[k : k + 330]
                if ex == "E":
                    bt = CB.lienard_batch(part, *part[0].get("limits", (0.53, 2.0)))
                    bt.amp_feedback = part[0].get("amp_feedback", True)
                    bt.rd_mode = part[0].get("rd_mode", "inversion")
                else:
                    bt = CB.spacecraft_batch(part)
                t, Z, failed = CB.run(bt, horizon, h, every=10)
                sl = CB.slices(bt)
                for i, c in enumerate(part):
                    row = {kk: c.get(kk, "") for kk in keys[2:10]}
                    extra = {kk: v for kk, v in c.items() if kk not in keys}
                    extra = {
                        kk: (
                            v if isinstance(v, (str, bool)) else np.round(np.asarray(v), 4).tolist()
                        )
                        for kk, v in extra.items()
                    }
                    row.update(stage=stage, example=ex, extra=str(extra) if extra else "")
                    if np.isfinite(failed[i]):
                        row["failed_at"] = round(float(failed[i]), 3)
                    else:
                        X = Z[:, i, :]
                        if ex == "E":
                            m = lienard_metrics(t, X[:, :2], X[:, sl["xr1"]], X[:, sl["u"]][:, 0])
                        else:
                            m = spacecraft_metrics(t, X[:, :3])
                        row.update({kk: round(v, 4) for kk, v in m.items()})
                        summary.append(m)
                    wr.writerow(row)
            n_fail = len(cfgs) - len(summary)
            if ex == "E":
                small = sum(m["x2max"] < 2 for m in summary)
                best = min(summary, key=lambda m: m["rms1"]) if summary else {}
                print(
                    f"{stage}: {len(cfgs)} configs, {n_fail} stopped, {small} off the large cycle "
                    f"(|x2| < 2); best rms1 {best.get('rms1', float('nan')):.3f} "
                    f"(emax1 {best.get('emax1', float('nan')):.3f}) [{time.time() - t0:.0f} s]",
                    flush=True,
                )
            else:
                x20 = np.array([m["x20"] for m in summary])
                print(
                    f"{stage}: {len(cfgs)} configs, {n_fail} stopped, {np.sum(x20 <= 0.05)} with "
                    f"||x(20)|| <= 0.05; best {x20.min():.3f}, median {np.median(x20):.3f} "
                    f"[{time.time() - t0:.0f} s]",
                    flush=True,
                )
    print(f"wrote {out}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--search", action="store_true", help="re-run the screening stages first")
    ap.add_argument("--no-finalists", action="store_true", help="skip the finalist runs")
    ap.add_argument("--stages", default="", help="comma-separated stage ids to screen (E1,S3)")
    ap.add_argument("--h", type=float, default=1e-3, help="step of the finalist runs")
    args = ap.parse_args(argv)
    if args.search:
        run_search(stages=[s for s in args.stages.split(",") if s])
    if args.no_finalists:
        return 0
    rows = run_finalists(args.h)
    print_table(rows)
    print("\n### Yardstick: known-model saturated feedback linearisation (case E limits)\n")
    for kp, kd in ((1.0, 1.0), (4.0, 1.6)):
        for x0 in ([1.0, 1.0], [0.0, W]):
            r = ideal_saturated_tracking(kp, kd, x0)
            print(f"k_p {kp}, k_d {kd}, x(0) {np.round(x0, 3).tolist()}: {_fmt(r)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
