"""``refswarm reproduce`` for Chapter 2 (Figures 2.2-2.12).

Each name runs the dissertation's proposed controller in the figure's constrained case (main
columns) and the figure's comparison case (columns with the suffix ``_b``), writes
``figure.png``, ``trajectory.csv`` and ``metrics.json``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from refswarm.agents.control.compensator import lyapunov
from refswarm.agents.control.saturation import clip_amplitude, rk4_overshoot_bound
from refswarm.dynamics.integrate import Trajectory
from refswarm.dynamics.integrate import simulate as integrate
from refswarm.missions.reproduce import ch2_setups as setups
from refswarm.missions.reproduce.output import columns_of, figure, write_csv, write_metrics
from refswarm.missions.reproduce.registry import Example


@dataclass
class Run:
    """A simulated setup with the signals every Chapter 2 figure needs."""

    setup: setups.Setup
    traj: Trajectory
    #: the compensator's ``u`` after every RK4 step, before the post-step amplitude clamp
    u_commanded: np.ndarray = field(default_factory=lambda: np.zeros((0, 1)))

    @property
    def t(self) -> np.ndarray:
        return self.traj.t

    @property
    def n(self) -> int:
        return self.setup.controller.n

    @property
    def x(self) -> np.ndarray:
        return self.traj.x[:, : self.n]

    @property
    def xc(self) -> np.ndarray:
        return self.traj.x[:, self.n :]

    @property
    def xr1(self) -> np.ndarray:
        return self.xc[:, self.setup.controller.slices["xr1"]]

    @property
    def xd(self) -> np.ndarray:
        return self.setup.desired(self.t)[0]

    @property
    def u(self) -> np.ndarray:
        return self.traj.outputs["u"]

    @property
    def du(self) -> np.ndarray:
        """Applied control rate at each sample (stage 1 of the step, §3.4)."""
        return self.traj.outputs["du"]

    @property
    def diverged_at(self) -> float | None:
        return None if self.traj.diverged is None else self.traj.diverged.t

    def window(self, t0: float, t1: float) -> np.ndarray:
        return (self.t >= t0 - 1e-9) & (self.t <= t1 + 1e-9)

    def lyapunov(self, every: int = 1, theta2_weight: float = 0.5) -> np.ndarray:
        """Corrected Lyapunov function (2.50) along the run (V0-V2 only; F5 weight ½)."""
        ctrl = self.setup.controller
        return np.array(
            [
                lyapunov(ctrl, self.xc[k], self.x[k], self.setup.true, theta2_weight)
                for k in range(0, self.t.size, every)
            ]
        )

    def limit_report(self) -> dict:
        """Theorem 2.4.1's limits observed on the command before the clamp, at every step.

        The clamp may move ``u`` by the RK4 discretisation overshoot only,
        :func:`rk4_overshoot_bound` ``= h du_max / 2`` (with no rate bound: ``h/2`` times the
        largest sampled candidate rate ``du*``); and every step's increment of the command obeys
        ``|u(t+h) - u(t)| <= h du_max``.  A step that breaks either counts as a violation.
        """
        lim = self.setup.controller.limits
        h = self.setup.h
        pre = self.u_commanded
        if np.isfinite(lim.du_max):
            tol = rk4_overshoot_bound(h, lim.du_max)
        else:
            tol = rk4_overshoot_bound(h, float(np.max(np.abs(self.traj.outputs["du_star"]))))
        post = clip_amplitude(pre, lim.u_max)
        u0 = self.traj.x[0, self.n :][self.setup.controller.slices["u"]]
        prev = np.vstack([u0[None, :], post[:-1]])
        move = np.max(np.abs(pre - post), axis=1) if pre.size else np.zeros(0)
        rate = np.max(np.abs(pre - prev), axis=1) / h if pre.size else np.zeros(0)
        bad = (move > tol * (1 + 1e-9) + 1e-15) | (rate > lim.du_max * (1 + 1e-9))
        return {
            "clamp_tolerance": float(tol),
            "max_clamp_move": float(move.max(initial=0.0)),
            "max_commanded_rate": float(rate.max(initial=0.0)),
            "saturation_violations": int(np.count_nonzero(bad)),
        }


def simulate(setup: setups.Setup, every: int = 1) -> Run:
    """Run ``setup`` over its horizon, logging every ``every`` steps and the command before the
    clamp at every step; divergence ends the run early."""
    loop = setup.closed_loop()
    sl = setup.controller.slices["u"]
    n = loop.n
    commanded: list[np.ndarray] = []

    def post_step(t: float, z: np.ndarray) -> np.ndarray:
        commanded.append(z[n:][sl].copy())
        return loop.post_step(t, z)

    traj = integrate(
        loop.rhs,
        loop.z0,
        setup.horizon,
        setup.h,
        post_step=post_step,
        observe=loop.observe,
        every=every,
        stop_on_divergence=True,
    )
    m = setup.controller.m
    return Run(setup, traj, np.array(commanded).reshape(-1, m))


@cache
def lienard_run(case: str) -> Run:
    """Cached run of Example 2.5.1 case A-F2 with the default (proposed) configuration."""
    return simulate(setups.lienard(case))


@cache
def spacecraft_run(saturated: bool) -> Run:
    return simulate(setups.spacecraft(saturated))


@cache
def scalar_run(du_max: float) -> Run:
    return simulate(setups.scalar(du_max))


# --------------------------------------------------------------------------- metrics
def _inf_norm(a: np.ndarray) -> np.ndarray:
    return np.max(np.abs(a), axis=1)


def _masked_max(values: np.ndarray, mask: np.ndarray) -> float | None:
    return float(np.max(values[mask])) if mask.any() else None


def run_metrics(run: Run) -> dict:
    """Numbers that the acceptance criteria (docs/ch02-saturation.md §6) speak of."""
    lim = run.setup.controller.limits
    x, t = run.x, run.t
    m: dict = {
        "horizon_s": float(t[-1]),
        "diverged_at_s": run.diverged_at,
        "u_max_limit": lim.u_max,
        "du_max_limit": lim.du_max,
        "max_abs_u": float(np.max(np.abs(run.u))),
        "max_abs_du": float(np.max(np.abs(run.du))),
        "max_norm_x": float(np.max(_inf_norm(x))),
        "final_norm_x": float(_inf_norm(x[-1:])[0]),
        "min_x": np.min(x, axis=0).tolist(),
        "max_x": np.max(x, axis=0).tolist(),
        "max_abs_e_after_5s": _masked_max(_inf_norm(x - run.xr1), run.window(5, t[-1])),
        **run.limit_report(),
    }
    if np.isfinite(lim.u_max):
        m["saturated_fraction"] = float(np.mean(np.any(np.abs(run.u) >= lim.u_max - 1e-9, axis=1)))
    if run.window(5, t[-1]).any():
        m["max_norm_x_after_5s"] = float(np.max(_inf_norm(x[run.window(5, t[-1])])))
    if run.setup.desired.kind != "zero":
        err = _inf_norm(x - run.xd)
        ref_err = _inf_norm(run.xr1 - run.xd)
        t_end = float(t[-1])
        w = run.window(max(t_end - 5.0, 0.0), t_end)
        m["max_track_error_last_5s"] = float(np.max(err[w]))
        m["max_ref_error_last_5s"] = float(np.max(ref_err[w]))
        m["max_plant_ref_error_last_5s"] = float(np.max(_inf_norm(x - run.xr1)[w]))
        if t_end >= 50.0 - 1e-9:
            w10 = run.window(10.0, 50.0)
            e1 = (x - run.xd)[w10, 0]
            m["rms_track_error_10_50"] = float(np.sqrt(np.mean(e1**2)))
            m["max_track_error_10_50"] = float(np.max(np.abs(e1)))
    return m


# --------------------------------------------------------------------------- output
def _columns(run: Run, suffix: str = "") -> dict[str, np.ndarray]:
    cols: dict[str, np.ndarray] = {}
    if not suffix:
        cols["t"] = run.t
    else:
        cols["t" + suffix] = run.t
    cols.update(columns_of("x", run.x, suffix))
    cols.update(columns_of("xr", run.xr1, suffix))
    if run.setup.desired.kind != "zero":
        cols.update(columns_of("xd", run.xd, suffix))
    cols.update(columns_of("u", run.u, suffix))
    cols.update(columns_of("du", run.du, suffix))
    return cols


def _write(out: Path, main: Run, comp: Run | None, fig, metrics: dict) -> dict:
    cols = _columns(main)
    if comp is not None:
        cols.update(_columns(comp, "_b"))
    write_csv(out / "trajectory.csv", cols)
    fig.savefig(out / "figure.png", dpi=110)
    figure().close(fig)
    write_metrics(out / "metrics.json", metrics)
    return metrics


def _lienard_panels(axes, run: Run, title: str, rate_scale: float, show_desired: bool) -> None:
    t = run.t
    for i, ax in enumerate(axes[:2]):
        ax.plot(t, run.x[:, i], "b-", label=f"$x_{i + 1}$")
        ax.plot(t, run.xr1[:, i], "r--", label=f"$x_{{r1,{i + 1}}}$")
        if show_desired:
            ax.plot(t, run.xd[:, i], "k:", label=f"$x_{{d,{i + 1}}}$")
        ax.legend(loc="upper right", fontsize=7)
        ax.grid(alpha=0.3)
    axes[0].set_title(title, fontsize=9)
    lab = r"$\dot u$" if rate_scale == 1 else rf"${rate_scale:g}\,\dot u$"
    axes[2].plot(t, run.u[:, 0], "b-", label="$u$")
    axes[2].plot(t, rate_scale * run.du[:, 0], "g--", label=lab)
    axes[2].legend(loc="upper right", fontsize=7)
    axes[2].grid(alpha=0.3)
    axes[2].set_xlabel("time [s]")


def _lienard_pair(out: Path, main_case: str, comp_case: str | None, titles, scales) -> dict:
    plt = figure()
    main = lienard_run(main_case)
    comp = lienard_run(comp_case) if comp_case else None
    ncols = 2 if comp else 1
    fig, axes = plt.subplots(3, ncols, figsize=(5.2 * ncols, 7.5), squeeze=False)
    tracking = main.setup.desired.kind != "zero"
    _lienard_panels(axes[:, 0], main, titles[0], scales[0], tracking)
    if comp:
        _lienard_panels(axes[:, 1], comp, titles[1], scales[1], tracking)
    fig.tight_layout()
    metrics = {"main": run_metrics(main), "case": main_case}
    if comp:
        metrics["b"] = run_metrics(comp)
        metrics["case_b"] = comp_case
    return _write(out, main, comp, fig, metrics)


def reproduce_lienard_regulation(out: Path) -> dict:
    """Figures 2.2-2.3: regulation, case B (limits 1, 2) and case A (no limits)."""
    return _lienard_pair(
        out,
        "B",
        "A",
        ("Fig. 2.3: case B, $u_{max}=1$, $\\dot u_{max}=2$", "Fig. 2.2: case A"),
        (1, 0.1),
    )


def reproduce_lienard_tracking(out: Path) -> dict:
    """Figures 2.4-2.5: tracking, case D (0.6, 2) and case C (no limits)."""
    return _lienard_pair(
        out,
        "D",
        "C",
        ("Fig. 2.5: case D, $u_{max}=0.6$, $\\dot u_{max}=2$", "Fig. 2.4: case C"),
        (0.1, 0.1),
    )


def reproduce_lienard_excessive(out: Path) -> dict:
    """Figure 2.6: case E (0.53, 2) over 45 s, an infeasible amplitude bound."""
    return _lienard_pair(
        out, "E", None, ("Fig. 2.6: case E, $u_{max}=0.53$, $\\dot u_{max}=2$",), (1,)
    )


def reproduce_lienard_unaware(out: Path) -> dict:
    """Figure 2.7: case F, Theorem 2.4.1 (4, 1) against the saturation-unaware V2 baseline."""
    plt = figure()
    main, comp = lienard_run("F1"), lienard_run("F2")
    fig, axes = plt.subplots(2, 2, figsize=(10, 6))
    for i in range(2):
        ax = axes[i, 0]
        ax.plot(main.t, main.x[:, i], "b-", label=f"$x_{i + 1}$ (Thm 2.4.1)")
        ax.plot(main.t, main.xd[:, i], "k:", label=f"$x_{{d,{i + 1}}}$")
        ax.set_ylim(-2.5, 2.5)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        ax = axes[i, 1]
        w = main.t <= 5.0
        wb = comp.t <= 5.0
        ax.plot(main.t[w], main.x[w, i], "b-", label="Thm 2.4.1")
        ax.plot(comp.t[wb], comp.x[wb, i], "r--", label="unaware (V2)")
        ax.plot(main.t[w], main.xd[w, i], "k:", label="$x_d$")
        ax.set_ylim(-2.5, 6.5)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    axes[0, 0].set_title("Fig. 2.7 (left): case F, $u_{max}=4$, $\\dot u_{max}=1$", fontsize=9)
    axes[0, 1].set_title("Fig. 2.7 (right): first 5 s", fontsize=9)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    fig.tight_layout()
    mb = run_metrics(comp)
    big = np.nonzero(_inf_norm(comp.x) > 2.0)[0]
    mb["first_time_norm_x_above_2_s"] = float(comp.t[big[0]]) if big.size else None
    return _write(out, main, comp, fig, {"main": run_metrics(main), "b": mb})


def reproduce_spacecraft(out: Path) -> dict:
    """Figures 2.8-2.10: spacecraft regulation, saturated (1, 0.5) and unsaturated."""
    plt = figure()
    main, comp = spacecraft_run(True), spacecraft_run(False)
    fig, axes = plt.subplots(3, 3, figsize=(12, 8), sharex=True)
    for i in range(3):
        axes[0, i].plot(main.t, main.x[:, i], "b-", label="saturated")
        axes[0, i].plot(comp.t, comp.x[:, i], "r--", label="unsaturated")
        axes[0, i].set_ylabel(f"$x_{i + 1}$")
        axes[1, i].plot(main.t, main.u[:, i], "b-", label="saturated")
        axes[1, i].plot(comp.t, comp.u[:, i], "r--", label="unsaturated")
        axes[1, i].set_ylabel(f"$u_{i + 1}$")
        axes[2, i].plot(main.t, main.du[:, i], "b-", label="saturated")
        axes[2, i].plot(comp.t, 0.2 * comp.du[:, i], "r--", label="0.2 x unsaturated")
        axes[2, i].set_ylabel(rf"$\dot u_{i + 1}$")
        axes[2, i].set_xlabel("time [s]")
        for r in range(3):
            axes[r, i].grid(alpha=0.3)
            axes[r, i].legend(fontsize=6)
    axes[0, 1].set_title("Figs. 2.8-2.10: spacecraft, $u_{max}=1$, $\\dot u_{max}=0.5$", fontsize=9)
    fig.tight_layout()
    return _write(out, main, comp, fig, {"main": run_metrics(main), "b": run_metrics(comp)})


def _mu_figure(title: str, main: Run, mu: dict):
    plt = figure()
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    t = main.t
    axes[0].plot(t, main.xd[:, 0], "k:", label="desired")
    axes[0].plot(mu["t"], mu["x"], "r--", label=mu["label"])
    axes[0].plot(t, main.x[:, 0], "b-", label="proposed (Thm 2.4.1)")
    axes[1].plot(mu["t"], mu["u"], "r--")
    axes[1].plot(t, main.u[:, 0], "b-")
    axes[2].plot(mu["t"], mu["du"], "r--")
    axes[2].plot(t, main.du[:, 0], "b-")
    axes[0].set_ylabel("state")
    axes[1].set_ylabel("control")
    axes[2].set_ylabel("control rate")
    axes[2].set_xlabel("time [s]")
    axes[0].legend(fontsize=7)
    axes[0].set_title(title, fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _mu_case(out: Path, du_max: float, title: str) -> dict:
    from refswarm.missions.reproduce.ch2_mu import run_mu_modification

    main = scalar_run(du_max)
    mu = run_mu_modification(du_max)
    label = "µ-modification (reconstructed)"
    fig = _mu_figure(title, main, {"t": mu.t, "x": mu.x, "u": mu.u, "du": mu.du, "label": label})
    cols = _columns(main)
    cols.update({"t_b": mu.t, "x1_b": mu.x, "xd1_b": mu.x_d, "u1_b": mu.u, "du1_b": mu.du})
    write_csv(out / "trajectory.csv", cols)
    fig.savefig(out / "figure.png", dpi=110)
    figure().close(fig)
    finite_du = mu.du[np.isfinite(mu.du)]
    b = {
        "rms_track_error_10_50": mu.rms_error(10.0, 50.0),
        "max_abs_u": float(np.max(np.abs(mu.u))),
        "max_abs_du": float(np.max(np.abs(finite_du))) if finite_du.size else None,
        "diverged_at_s": None if mu.diverged is None else mu.diverged.t,
    }
    metrics = {"main": run_metrics(main), "b": b, "b_method": label}
    write_metrics(out / "metrics.json", metrics)
    return metrics


def reproduce_mu_amplitude(out: Path) -> dict:
    """Figure 2.11: Example 2.5.3 with u_max = 0.94, no rate limit, against the µ-modification."""
    return _mu_case(out, np.inf, "Fig. 2.11: $u_{max}=0.94$, no rate limit")


def reproduce_mu_rate(out: Path) -> dict:
    """Figure 2.12: Example 2.5.3 with u_max = 0.94 and du_max = 3, against the µ-modification."""
    return _mu_case(out, 3.0, "Fig. 2.12: $u_{max}=0.94$, $\\dot u_{max}=3$")


EXAMPLES = {
    "ch2-lienard-regulation": Example(
        reproduce_lienard_regulation, "Figs 2.2-2.3 Lienard regulation"
    ),
    "ch2-lienard-tracking": Example(reproduce_lienard_tracking, "Figs 2.4-2.5 Lienard tracking"),
    "ch2-lienard-excessive": Example(reproduce_lienard_excessive, "Fig 2.6 excessive constraint"),
    "ch2-lienard-unaware": Example(
        reproduce_lienard_unaware, "Fig 2.7 saturation-unaware baseline"
    ),
    "ch2-spacecraft": Example(reproduce_spacecraft, "Figs 2.8-2.10 spacecraft regulation"),
    "ch2-mu-amplitude": Example(reproduce_mu_amplitude, "Fig 2.11 vs mu-modification, amplitude"),
    "ch2-mu-rate": Example(reproduce_mu_rate, "Fig 2.12 vs mu-modification, amplitude+rate"),
}
