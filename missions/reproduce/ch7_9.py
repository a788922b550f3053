"""Chapters 7-9 reproductions (spec ch07-09, profile R1 unless a run is labelled otherwise).

Each name writes ``figure.png``, ``trajectory.csv`` (main run: ``t``, true states ``x1..``,
estimates ``xhat1..`` (Ch. 7/8: predicted x1 then observed x2; Ch. 9: predicted output then
``v1..``), ``y_d1..`` where there is a reference, inputs ``u1..``, the estimator error ``eps1..``)
and ``metrics.json`` with the printed design numbers, the bound of the set D and one block per
run.  Extra runs (as printed, high-bandwidth estimator, other Theta1(3,2)) are written to
``trajectory_<label>.csv`` and labelled in the metrics.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from refswarm.agents.control.observers.riccati import riccati_like
from refswarm.missions.reproduce import ch7_9_setups as S
from refswarm.missions.reproduce.output import columns_of, figure, write_csv, write_metrics
from refswarm.missions.reproduce.registry import Example

R2D = 180.0 / math.pi
SAMPLE = 0.01
#: a shorter horizon for every run (None: the printed ones); the test suite sets ~1 s to run
#: each writer, its CSV and its figure, without the 28-154 s of the printed horizons
HORIZON_S: float | None = None


def _run(setup: S.Setup, label: str) -> tuple[S.Result, dict]:
    start = time.perf_counter()
    horizon = setup.horizon if HORIZON_S is None else min(HORIZON_S, setup.horizon)
    res = S.run(setup, horizon=horizon, sample=SAMPLE)
    info = {
        "label": label,
        "h": setup.h,
        "horizon": horizon,
        "integrator": "RK4 fixed step",
        "wall_s": round(time.perf_counter() - start, 2),
        "diverged_at": res.diverged,
        **setup.info,
    }
    return res, info


def _after(t: np.ndarray, t_min: float) -> np.ndarray:
    """Samples from ``t_min`` on; a run shorter than that (``HORIZON_S``) keeps its last one."""
    return t >= min(t_min, float(t[-1]))


def _sup(a: np.ndarray, t: np.ndarray, t_min: float) -> list[float]:
    sel = _after(t, t_min)
    if not np.any(sel):
        return []
    return np.max(np.abs(np.atleast_2d(a.T).T[sel]), axis=0).tolist()


def _estimates(res: S.Result) -> np.ndarray:
    L = res.log
    parts = [L["xhat1"]]
    parts.append(L["xhat2"] if "xhat2" in L else L["v"])
    return np.hstack(parts)


def _columns(res: S.Result, deg: bool = False) -> dict[str, np.ndarray]:
    k = R2D if deg else 1.0
    L = res.log
    cols = {"t": res.t, **columns_of("x", res.x * k)}
    if "v" in L:  # Chapter 9: predicted output xhat1.., predictor state v1..
        cols.update(columns_of("xhat", L["xhat1"] * k))
        cols.update(columns_of("v", L["v"] * k))
    else:  # Chapters 7-8: predicted x1 then observed x2, aligned with x1..xn
        cols.update(columns_of("xhat", _estimates(res) * k))
    if "yd" in L:
        cols.update(columns_of("y_d", L["yd"] * k))
    if L["u"].size:
        cols.update(columns_of("u", L["u"]))
    cols.update(columns_of("eps", L["eps"] * k))
    if "omega" in L and "v" not in L:
        cols.update(columns_of("omega", L["omega"]))
    for key in ("V", "Vo"):
        if key in L:
            cols[key] = L[key].ravel()
    return cols


def _write(out: Path, res: S.Result, label: str | None, deg: bool = False) -> None:
    name = "trajectory.csv" if label is None else f"trajectory_{label}.csv"
    write_csv(out / name, _columns(res, deg))


def _first_entry(t, V, level) -> float | None:
    """Time after which ``V <= level`` holds until the end (None if never)."""
    bad = np.nonzero(V > level)[0]
    if bad.size == 0:
        return 0.0
    if bad[-1] + 1 >= t.size:
        return None
    return float(t[bad[-1] + 1])


def _roots(A, S_, Q) -> dict:
    r = riccati_like(A, S_, Q)
    return {"min": np.diag(r.p_min).tolist(), "max": np.diag(r.p_max).tolist()}


def _tracking(res: S.Result, t_list, m: int | None = None) -> dict:
    L = res.log
    m = L["yd"].shape[1] if m is None else m
    err = res.x[:, :m] - L["yd"]
    return {f"y_minus_yd_sup_t_ge_{tt:g}": _sup(err, res.t, tt) for tt in t_list}


def _panel(ax, t, series, title, ylim=None):
    for lab, y, st in series:
        ax.plot(t, y, st, label=lab, lw=1)
    ax.set_title(title, fontsize=9)
    if ylim:
        ax.set_ylim(*ylim)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)


# --------------------------------------------------------------------------------------------


def run_ch7_ex1(out: Path) -> dict:
    setup = S.ch7_ex1(h=2e-4)
    res, info = _run(setup, "R1")
    _write(out, res, None)
    d = setup.ctrl.d
    t, L = res.t, res.log
    V = L["V"].ravel()
    eps_sup = _sup(L["eps"], t, 0.5)[0]
    b_printed = d.bound(0.38)
    b_measured = 3 * eps_sup**2 * d.lambda_M
    e = res.x - _estimates(res)
    osc = S.Oscillator()
    X1, X2 = np.meshgrid(np.linspace(-15, 15, 601), np.linspace(-3, 5, 1601))
    w2_min = float(osc.w2(X1, X2).min())
    m = {
        "run": info,
        "p1": float(d.P1[0, 0]),
        "p2": float(d.P2[0, 0]),
        "p1_roots": _roots(-10.0, 1.0, 10.0),
        "p2_roots": _roots(-100.0, -10.0, 80.0),
        "lambda_max_M": d.lambda_M,
        "bound_D_eps_0p38": b_printed,
        "bound_D_printed": 0.019,
        "bound_D_measured_eps": b_measured,
        "w2_min_grid": w2_min,
        "eps_sup_t_ge_0p5": eps_sup,
        "V_max_t_ge_1": float(V[_after(t, 1)].max()),
        "V_max_t_ge_2": float(V[_after(t, 2)].max()),
        "t_enter_D": _first_entry(t, V, b_printed),
        "x1_err_sup_t_ge_1": float(np.abs(e[_after(t, 1), 0]).max()),
        "x2_err_sup_t_ge_1": float(np.abs(e[_after(t, 1), 1]).max()),
        "xhat2_peak": float(L["xhat2"].max()),
        "e2_0": float(L["e2"][0, 0]),
        "e1_range": [float(L["e1"].min()), float(L["e1"].max())],
        "e2_range": [float(L["e2"].min()), float(L["e2"].max())],
        "x_range": [res.x.min(0).tolist(), res.x.max(0).tolist()],
        "w2_grid": "x1 in [-15, 15] (601 pts), x2 in [-3, 5] (1601 pts)",
    }
    plt = figure()
    fig, ax = plt.subplots(2, 2, figsize=(10, 6))
    xh = _estimates(res)
    _panel(ax[0, 0], t, [("x1", res.x[:, 0], "-"), ("x1 hat", xh[:, 0], "--")], "Fig 7.2 x1")
    _panel(ax[1, 0], t, [("x2", res.x[:, 1], "-"), ("x2 hat", xh[:, 1], "--")], "Fig 7.2 x2")
    e1, e2 = L["e1"].ravel(), L["e2"].ravel()
    th = np.linspace(0, 2 * np.pi, 200)
    ell = (
        np.sqrt(b_printed / d.P1[0, 0]) * np.cos(th),
        np.sqrt(b_printed / d.P2[0, 0]) * np.sin(th),
    )
    ax[0, 1].plot(e1, e2, lw=1)
    ax[0, 1].set_title("Fig 7.3 (e1, e2)", fontsize=9)
    ax[1, 1].plot(e1, e2, lw=1)
    ax[1, 1].plot(*ell, "k--", label="D (eps = 0.38)")
    ax[1, 1].set_xlim(-0.2, 0.2)
    ax[1, 1].set_ylim(-0.2, 0.2)
    ax[1, 1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "figure.png", dpi=110)
    plt.close(fig)
    write_metrics(out / "metrics.json", m)
    return m


def _ex2_metrics(res: S.Result, info: dict) -> dict:
    t, L = res.t, res.log
    e = res.x - _estimates(res)
    return {
        "run": info,
        "eps_sup_t_ge_0p5": _sup(L["eps"], t, 0.5),
        "x1_err_sup_t_ge_1": _sup(e[:, :2], t, 1.0),
        "x2_err_sup_t_ge_1": _sup(e[:, 2:], t, 1.0),
        "x2_err_sup_t_ge_2": _sup(e[:, 2:], t, 2.0),
        # x2 enters f1 through sin/cos only: observable modulo 2 pi
        "x2_err_mod_2pi_sup_t_ge_2": _sup(
            e[:, 2:] - 2 * np.pi * np.round(e[:, 2:] / (2 * np.pi)), t, 2.0
        ),
        "V_max_t_ge_2": float(L["V"][_after(t, 2)].max()),
        "omega_range": [L["omega"].min(0).tolist(), L["omega"].max(0).tolist()],
        "x_range": [res.x.min(0).tolist(), res.x.max(0).tolist()],
    }


def run_ch7_ex2(out: Path) -> dict:
    corr = S.ch7_ex2(exponent=3, printed_sign=False, h=2e-4)
    printed = S.ch7_ex2(exponent=2, printed_sign=True, h=2e-4)
    r1, i1 = _run(corr, "corrected_A17_A18")
    r2, i2 = _run(printed, "as_printed")
    _write(out, r1, None)
    _write(out, r2, "as_printed")
    d = corr.ctrl.d
    m1 = _ex2_metrics(r1, i1)
    eps = m1["eps_sup_t_ge_0p5"]
    m = {
        "P1": np.diag(d.P1).tolist(),
        "P2": np.diag(d.P2).tolist(),
        "P2_roots": _roots(-30.0 * np.eye(2), -10.0 * np.eye(2), 8.0 * np.eye(2)),
        "D": np.diag(d.D).tolist(),
        "Q1bar": np.diag(d.Q1 - 2 * d.K).tolist(),
        "lambda_max_M": d.lambda_M,
        "bound_D_measured_eps": 3 * max(eps) ** 2 * d.lambda_M,
        "det_W2": 9.0,
        "runs": {"corrected": m1, "as_printed": _ex2_metrics(r2, i2)},
    }
    plt = figure()
    fig, ax = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
    for col, (r, lab) in enumerate(((r1, "corrected (exp 3, +)"), (r2, "as printed (exp 2, -)"))):
        xh = _estimates(r)
        for i, nm in enumerate(("x11", "x12", "x2")):
            _panel(ax[i, col], r.t, [(nm, r.x[:, i], "-"), (nm + " hat", xh[:, i], "--")], lab)
    fig.tight_layout()
    fig.savefig(out / "figure.png", dpi=110)
    plt.close(fig)
    write_metrics(out / "metrics.json", m)
    return m


def _heli_obs_metrics(res: S.Result, info: dict) -> dict:
    t, L = res.t, res.log
    e = (res.x - _estimates(res)) * R2D
    m = {
        "run": info,
        "eta_err_sup_deg_t_ge_5": _sup(e[:, :3], t, 5.0),
        "nu_err_sup_degps_t_ge_2": _sup(e[:, 3:], t, 2.0),
        "nu_err_sup_degps_t_ge_5": _sup(e[:, 3:], t, 5.0),
        "eps_sup_t_ge_2_degps": _sup(L["eps"] * R2D, t, 2.0),
        "psi_final_deg": float(res.x[-1, 2] * R2D),
        "theta_range_deg": [float(res.x[:, 1].min() * R2D), float(res.x[:, 1].max() * R2D)],
        "r_range_degps": [float(res.x[:, 5].min() * R2D), float(res.x[:, 5].max() * R2D)],
    }
    for key in ("V", "Vo"):
        if key in L:
            m[f"{key}_max_t_ge_2"] = float(L[key][_after(t, 2)].max())
    return m


def _heli_obs_figure(out: Path, runs: list[tuple[S.Result, str]], title: str) -> None:
    plt = figure()
    fig, ax = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    names = ("phi", "theta", "psi", "p", "q", "r")
    r0 = runs[0][0]
    for i in range(6):
        a = ax[i % 3, i // 3]
        series = [(names[i], r0.x[:, i] * R2D, "k-")]
        for r, lab in runs:
            series.append((f"{names[i]} hat {lab}", _estimates(r)[:, i] * R2D, "--"))
        _panel(a, r0.t, series, f"{title}: {names[i]} [deg or deg/s]")
    fig.tight_layout()
    fig.savefig(out / "figure.png", dpi=110)
    plt.close(fig)


def run_ch7_ex3(out: Path) -> dict:
    a, ia = _run(S.ch7_ex3(theta32=-0.02), "theta1_32_-0.02")
    b, ib = _run(S.ch7_ex3(theta32=-20.0), "theta1_32_printed_-20")
    _write(out, a, None, deg=True)
    _write(out, b, "theta1_32_printed", deg=True)
    d = a.setup.ctrl.d
    m = {
        "note": "input tau(t) not printed (A-21): true-state PD with model compensation (D-7)",
        "P1_max_root": np.diag(d.P1).tolist(),
        "P2_max_root": np.diag(d.P2).tolist(),
        "P1_roots": _roots(-4.0 * np.eye(3), np.eye(3), 12.0 * np.eye(3)),
        "P2_roots": _roots(-40.0 * np.eye(3), -4.0 * np.eye(3), 40.0 * np.eye(3)),
        "lambda_max_M": d.lambda_M,
        "runs": {
            "theta1_32_-0.02": _heli_obs_metrics(a, ia),
            "theta1_32_printed_-20": _heli_obs_metrics(b, ib),
        },
    }
    _heli_obs_figure(out, [(a, "")], "Figs 7.6-7.7 (Theta1(3,2) = -0.02)")
    write_metrics(out / "metrics.json", m)
    return m


def run_ch7_quantized(out: Path) -> dict:
    runs = {
        "unquantised": S.ch7_ex3(),
        "quantised_filtered": S.ch7_ex3(quantised=True, smoothing=True),
        "quantised_unfiltered": S.ch7_ex3(quantised=True, smoothing=False),
        "quantised_filtered_zoh1kHz_noise": S.ch7_ex3(
            quantised=True, smoothing=True, sample_period=1e-3, noise_std=2e-4, seed=7
        ),
    }
    results, m = {}, {"quantisation_step_rad": math.pi / 2048, "filter": "zeta=sqrt(2)/2, wn=10"}
    for lab, st in runs.items():
        r, i = _run(st, lab)
        results[lab] = r
        _write(out, r, None if lab == "quantised_filtered" else lab, deg=True)
        m[lab] = _heli_obs_metrics(r, i)
    q = results["quantised_filtered"]
    nf = q.setup.info["nf"]
    # Fig. 7.9 comparison signal J^-1(y_f) z (AC-7.5-b)
    jz = np.array(
        [S.heli.J_inv(row[:3]) @ z for row, z in zip(q.s[:, :nf], q.log["z"], strict=True)]
    )
    m["quantised_filtered"]["Jinv_z_minus_nu_sup_degps_t_ge_5"] = _sup(
        (jz - q.x[:, 3:]) * R2D, q.t, 5.0
    )
    _heli_obs_figure(
        out,
        [(results["quantised_filtered"], "q+filter"), (results["quantised_unfiltered"], "q")],
        "Fig 7.8",
    )
    write_metrics(out / "metrics.json", m)
    return m


# --------------------------------------------------------------------------------------------


def _ctrl_metrics(res: S.Result, info: dict, t_track, t_obs: float) -> dict:
    t, L = res.t, res.log
    e = res.x - _estimates(res) if "xhat2" in L else res.x[:, : L["xhat1"].shape[1]] - L["xhat1"]
    m = {"run": info, **_tracking(res, t_track)}
    m[f"obs_err_sup_t_ge_{t_obs:g}"] = _sup(e, t, t_obs)
    m["eps_sup_t_ge_0p5"] = _sup(L["eps"], t, 0.5)
    m["u_min"] = L["u"].min(0).tolist()
    m["u_max"] = L["u"].max(0).tolist()
    m["u_range_t_ge_0p5"] = [
        L["u"][_after(t, 0.5)].min(0).tolist(),
        L["u"][_after(t, 0.5)].max(0).tolist(),
    ]
    m["x_range"] = [res.x.min(0).tolist(), res.x.max(0).tolist()]
    if "xhat2" in L:
        m["xhat2_peak"] = L["xhat2"].max(0).tolist()
    if "omega" in L and "v" not in L:
        m["omega_range"] = [L["omega"].min(0).tolist(), L["omega"].max(0).tolist()]
    return m


def _ctrl_figure(out: Path, runs: list[tuple[S.Result, str]], deg: bool = False) -> None:
    k = R2D if deg else 1.0
    plt = figure()
    r0 = runs[0][0]
    m = r0.log["yd"].shape[1]
    nu = r0.log["u"].shape[1]
    fig, ax = plt.subplots(
        m + nu, len(runs), figsize=(5 * len(runs), 2.6 * (m + nu)), squeeze=False
    )
    for c, (r, lab) in enumerate(runs):
        for i in range(m):
            _panel(
                ax[i, c],
                r.t,
                [
                    (f"y{i + 1}", r.x[:, i] * k, "k-"),
                    (f"y{i + 1} hat", r.log["xhat1"][:, i] * k, "--"),
                    (f"y_d{i + 1}", r.log["yd"][:, i] * k, ":"),
                ],
                lab,
            )
        for j in range(nu):
            _panel(ax[m + j, c], r.t, [(f"u{j + 1}", r.log["u"][:, j], "-")], lab)
    fig.tight_layout()
    fig.savefig(out / "figure.png", dpi=100)
    plt.close(fig)


def run_ch8_ex1(out: Path) -> dict:
    st = S.ch8_ex1(h=2e-4)
    r, i = _run(st, "R1_umax5")
    _write(out, r, None)
    d, tr = st.ctrl.d, st.ctrl.tr
    m = {
        "p1o": float(d.P1[0, 0]), "p2o": float(d.P2[0, 0]),
        "p1t": float(tr.P1t[0, 0]), "p2t": float(tr.P2t[0, 0]),
        "lambda_max_No": d.lambda_M, "lambda_max_Nt": tr.lambda_Nt,
        "u_max": 5.0,
        "runs": {"R1_umax5": _ctrl_metrics(r, i, (2.0, 5.0, 6.0, 8.0), 2.0)},
    }  # fmt: skip
    eps = max(m["runs"]["R1_umax5"]["eps_sup_t_ge_0p5"])
    m["bound_Do_measured_eps"] = 3 * eps**2 * d.lambda_M
    m["Vo_max_t_ge_2"] = float(r.log["Vo"][_after(r.t, 2)].max())
    _ctrl_figure(out, [(r, "Figs 8.2-8.4 (u clipped at 5)")])
    write_metrics(out / "metrics.json", m)
    return m


def run_ch8_ex2(out: Path) -> dict:
    a, ia = _run(S.ch8_ex2(h=1e-4), "R1_printed_estimator")
    hb = S.ch8_ex2(est=S.high_bandwidth(S.EST_8_5_1, 300.0), h=1e-4)
    b, ib = _run(hb, "HB_kb300_tauf0.2ms")
    _write(out, a, None)
    _write(out, b, "HB")
    d, tr = a.setup.ctrl.d, a.setup.ctrl.tr
    m = {
        "P1o": np.diag(d.P1).tolist(), "P2o": np.diag(d.P2).tolist(),
        "P1t": np.diag(tr.P1t).tolist(), "P2t": np.diag(tr.P2t).tolist(),
        "P1o_roots": _roots(-35 * np.eye(2), np.eye(2), 35 * np.eye(2)),
        "P2o_roots": _roots(-500 * np.eye(2), -35 * np.eye(2), 160 * np.eye(2)),
        "D": np.diag(d.D).tolist(), "lambda_max_No": d.lambda_M, "lambda_max_Nt": tr.lambda_Nt,
        "note": "not reproducible as printed (spec 3.5): R1 is bounded but poor; HB diagnostic",
        "runs": {
            "R1": _ctrl_metrics(a, ia, (5.0,), 5.0),
            "HB": _ctrl_metrics(b, ib, (5.0,), 5.0),
        },
    }  # fmt: skip
    _ctrl_figure(out, [(a, "R1 (printed AIVSDE)"), (b, "HB (kb = 300, tau_f = 0.2 ms)")])
    write_metrics(out / "metrics.json", m)
    return m


def run_ch8_ex3(out: Path) -> dict:
    a, ia = _run(S.ch8_ex3(theta32=-0.02, h=1e-3), "theta1_32_-0.02")
    b, ib = _run(S.ch8_ex3(theta32=-20.0, h=1e-3), "theta1_32_printed_-20")
    _write(out, a, None, deg=True)
    _write(out, b, "theta1_32_printed", deg=True)
    d = a.setup.ctrl.d
    runs = {}
    for r, i in ((a, ia), (b, ib)):
        mm = _heli_obs_metrics(r, i)
        mm.update({k: (np.array(v) * R2D).tolist() for k, v in _tracking(r, (10.0,)).items()})
        t = r.t
        mm["u_range_t_ge_0p5"] = [
            r.log["u"][_after(t, 0.5)].min(0).tolist(),
            r.log["u"][_after(t, 0.5)].max(0).tolist(),
        ]
        runs[i["label"]] = mm
    m = {
        "P1o": np.diag(d.P1).tolist(), "P2o": np.diag(d.P2).tolist(),
        "P1t": 0.5, "P2t": 0.5, "lambda_max_No": d.lambda_M,
        "BT_Theta2": np.diag(S.B_HELI.T @ S.heli.THETA2).tolist(),
        "note": "y_d in deg; tracking errors in deg; A-19 Theta1(3,2) run both ways",
        "runs": runs,
    }  # fmt: skip
    _ctrl_figure(out, [(a, "Theta1(3,2) = -0.02"), (b, "printed -20")], deg=True)
    write_metrics(out / "metrics.json", m)
    return m


def run_ch9_ex1(out: Path) -> dict:
    main = S.ch9_ex1(h=2e-4)
    r, i = _run(main, "B5")
    _write(out, r, None)
    d, tr = main.ctrl.d, main.ctrl.tr
    runs = {"B5": _ctrl_metrics(r, i, (2.0, 3.0, 5.0, 6.0, 8.0), 2.0)}
    figs = [(r, "B = 5 (Fig 9.1)")]
    for B in (20.0, 40.0):
        rb, ib = _run(S.ch9_ex1(B=B, h=2e-4), f"B{B:g}")
        runs[f"B{B:g}"] = _ctrl_metrics(rb, ib, (2.0, 5.0, 8.0, 9.5), 2.0)
        _write(out, rb, f"B{B:g}")
    rm, im = _run(S.ch9_ex1(extra_2x1=True, h=2e-4), "modified_plant_9.69")
    runs["modified_plant_9.69"] = _ctrl_metrics(rm, im, (5.0, 7.0, 8.0), 2.0)
    _write(out, rm, "modified")
    figs.append((rm, "plant + 2 x1 (Fig 9.3)"))
    m = {
        "p1o": float(d.P1[0, 0]), "p2o": float(d.P2[0, 0]),
        "p2o_roots": _roots(-20.0, -10.0, 3.0),
        "p1t": float(tr.P1t[0, 0]), "p2t": float(tr.P2t[0, 0]),
        "lambda_max_No": d.lambda_No, "u_max": 5.0, "runs": runs,
    }  # fmt: skip
    _ctrl_figure(out, figs)
    write_metrics(out / "metrics.json", m)
    return m


def run_ch9_ex2(out: Path) -> dict:
    a, ia = _run(S.ch9_ex2(h=1e-4), "R1_printed_estimator")
    b, ib = _run(S.ch9_ex2(est=S.high_bandwidth(S.EST_9_5_1, 100.0), h=1e-4), "HB_kb100")
    _write(out, a, None)
    _write(out, b, "HB")
    d, tr = a.setup.ctrl.d, a.setup.ctrl.tr
    m = {
        "P1o": np.diag(d.P1).tolist(), "P2o": np.diag(d.P2).tolist(),
        "P1t": np.diag(tr.P1t).tolist(), "P2t": np.diag(tr.P2t).tolist(),
        "lambda_max_No": d.lambda_No,
        "note": "not reproducible as printed (spec 4.5): R1 fails; HB diagnostic (kb = 100)",
        "runs": {
            "R1": _ctrl_metrics(a, ia, (1.0, 4.0), 2.0),
            "HB": _ctrl_metrics(b, ib, (1.0, 4.0), 2.0),
        },
    }  # fmt: skip
    _ctrl_figure(out, [(a, "R1 (printed AIVSDE)"), (b, "HB (kb = 100)")])
    write_metrics(out / "metrics.json", m)
    return m


def run_ch9_ex3(out: Path) -> dict:
    a, ia = _run(S.ch9_ex3(theta32=-0.02, h=1e-3), "theta1_32_-0.02")
    b, ib = _run(S.ch9_ex3(theta32=-20.0, h=1e-3), "theta1_32_printed_-20")
    _write(out, a, None, deg=True)
    _write(out, b, "theta1_32_printed", deg=True)
    d = a.setup.ctrl.d
    runs = {}
    for r, i in ((a, ia), (b, ib)):
        mm = _ctrl_metrics(r, i, (5.0, 10.0), 5.0)
        for k in list(mm):
            if k.startswith(("y_minus", "obs_err", "eps")):
                mm[k + "_deg"] = (np.array(mm.pop(k)) * R2D).tolist()
        mm["phi_range_deg"] = [float(r.x[:, 0].min() * R2D), float(r.x[:, 0].max() * R2D)]
        runs[i["label"]] = mm
    m = {
        "P1o": np.diag(d.P1).tolist(), "P2o": np.diag(d.P2).tolist(),
        "P2o_roots": [_roots(-40.0, -20.0, 3.0), _roots(-20.0, -10.0, 3.0)],
        "P1t": 0.5, "P2t": 0.5, "lambda_max_No": d.lambda_No, "runs": runs,
    }  # fmt: skip
    _ctrl_figure(out, [(a, "Theta1(3,2) = -0.02"), (b, "printed -20")], deg=True)
    write_metrics(out / "metrics.json", m)
    return m


EXAMPLES = {
    "ch7-ex1": Example(run_ch7_ex1, "Example 7.4.1: scalar oscillator, Figs. 7.2-7.3"),
    "ch7-ex2": Example(run_ch7_ex2, "Example 7.4.2: m = 2 > p = 1, Figs. 7.4-7.5 (+ as printed)"),
    "ch7-ex3": Example(run_ch7_ex3, "Example 7.4.3: 3-DOF helicopter observer, Figs. 7.6-7.7"),
    "ch7-quantized": Example(run_ch7_quantized, "Section 7.5: quantised encoders, Fig. 7.8"),
    "ch8-ex1": Example(run_ch8_ex1, "Example 8.5.1: observer-based tracking, Figs. 8.2-8.4"),
    "ch8-ex2": Example(run_ch8_ex2, "Example 8.5.2: q = 1, Figs. 8.5-8.8 (R1 and HB)"),
    "ch8-ex3": Example(run_ch8_ex3, "Example 8.5.3: helicopter output feedback, Figs. 8.9-8.12"),
    "ch9-ex1": Example(run_ch9_ex1, "Example 9.5.1: model-free predictor, Figs. 9.1-9.3"),
    "ch9-ex2": Example(run_ch9_ex2, "Example 9.5.2: q = 1 predictor, Figs. 9.4-9.5 (R1, HB)"),
    "ch9-ex3": Example(run_ch9_ex3, "Example 9.5.3: helicopter, y = (phi, theta), Figs. 9.6-9.7"),
}
