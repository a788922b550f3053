"""Chapter 3 reproductions: Figure 3.2 (Section 3.4) and the flyable position-tracking extension.

- ``ch3-quadrotor-known``: Scenario A of spec ch03 §5.4 (known parameters, convention L,
  k_sz = 0.1), fixed-step RK4 at 1 ms.
- ``ch3-quadrotor``: Scenario B (Gamma1 = I8, Gamma2 = 1e-6 I12, Theta(0) = Theta^*, L,
  k_sz = 0.1), integrated with scipy's adaptive RK45 (rtol 1e-6, atol 1e-8, max step 1 ms):
  the first ~10 ms are stiff (e_tau(0) ~ -1.5e4 N), fixed-step RK4 at 0.1 ms diverges there
  (docs/ch03-quadrotor.md §5.4) and an adaptive step holds the transient at a cost of ~1.4e4 steps.  (Started
  after the transient, RK4 at 1 ms still diverges at t = 14 s: the adaptive mode stiffens
  slowly while the estimates drift.)
- ``ch3-quadrotor-position``: the flyable configuration (:mod:`refswarm.agents.quadrotor_flight`) with a
  vehicle 30 % heavier and with 20 % less inertia than the controller's model, following a
  horizontal circle (radius 5 m, 1 m/s, 10 m altitude) from hover at the circle's start.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from refswarm.agents.control.quadrotor import theta_star
from refswarm.agents.quadrotor_flight import FlyableQuadrotor, Setpoint, flyable_configuration
from refswarm.dynamics.integrate import simulate
from refswarm.dynamics.quadrotor import Quadrotor, QuadrotorParams, hover_state, perturbed
from refswarm.missions.reproduce.ch3_setups import desired, example_loop
from refswarm.missions.reproduce.output import columns_of, figure, write_csv, write_metrics
from refswarm.missions.reproduce.registry import Example

#: Spec ch03 §5.4, Scenario A sample table: t, roll, pitch, yaw [deg], z [m], ref roll, ref z.
SPEC_TABLE_A = np.array(
    [
        [0.0, 22.500, 22.500, 22.500, 10.000, 11.250, 0.000],
        [0.25, 14.809, 13.180, 14.058, 2.938, 8.138, -4.729],
        [0.5, 8.543, 0.558, 6.326, -5.664, 7.442, -7.446],
        [1.0, 9.496, -8.075, 5.099, -9.360, 9.476, -9.400],
        [2.0, 14.302, -14.228, 7.170, -9.966, 14.302, -9.967],
        [2.5, 15.009, -14.991, 7.509, -9.991, 15.009, -9.992],
        [5.0, 0.000, 0.000, 0.000, -10.002, 0.000, -10.000],
        [7.5, -15.000, 15.000, -7.500, -9.999, -15.000, -10.000],
    ]
)

HORIZON_EXAMPLE = 10.0
SAMPLE = 0.01


def run_example(adaptive: bool, convention: str = "L", horizon: float = HORIZON_EXAMPLE):
    """Simulate Scenario A (RK4, 1 ms) or B (RK45); returns ``(t, z, loop, solver_info)``."""
    loop = example_loop(adaptive, convention=convention)
    start = time.perf_counter()
    if not adaptive:
        traj = simulate(loop.rhs, loop.z0, horizon, 1e-3, every=int(round(SAMPLE / 1e-3)))
        info = {"integrator": "RK4 fixed step 1e-3 s", "steps": int(round(horizon / 1e-3))}
        t, z = traj.t, traj.x
    else:
        from scipy.integrate import solve_ivp

        t_eval = np.linspace(0.0, horizon, int(round(horizon / SAMPLE)) + 1)
        sol = solve_ivp(
            loop.rhs,
            (0.0, horizon),
            loop.z0,
            method="RK45",
            rtol=1e-6,
            atol=1e-8,
            max_step=1e-3,
            t_eval=t_eval,
        )
        if sol.status != 0:
            raise RuntimeError(f"RK45 failed: {sol.message}")
        info = {
            "integrator": "scipy RK45 rtol 1e-6 atol 1e-8 max_step 1e-3 s",
            "rhs_evaluations": int(sol.nfev),
        }
        t, z = sol.t, sol.y.T
    info["wall_s"] = time.perf_counter() - start
    return t, z, loop, info


def example_metrics(t: np.ndarray, z: np.ndarray, loop) -> dict:
    """Tracking figures of docs/ch03-quadrotor.md §5.5 for a Section 3.4 run."""
    xd = np.array([desired(tt)[0] for tt in t])
    att_err = np.degrees(np.max(np.abs(z[:, 3:6] - xd[:, :3]), axis=1))
    z_err = np.abs(z[:, 2] - xd[:, 3])
    ctrl = loop.controller
    k_sz = ctrl.design.k_sz
    th1s, th2s = theta_star(loop.plant.params, k_sz)
    d1 = np.array([np.linalg.norm(r[16:][ctrl.i_th1].reshape(4, 8) - th1s) for r in z])
    d2 = np.array([np.linalg.norm(r[16:][ctrl.i_th2].reshape(4, 12) - th2s) for r in z])

    def first_within(err, tol):
        bad = np.nonzero(err > tol)[0]
        return 0.0 if bad.size == 0 else float(t[min(bad[-1] + 1, t.size - 1)])

    p2 = np.array([loop.command(tt, r) for tt, r in zip(t, z, strict=True)])
    sag = float(max(0.0, z[: int(0.2 / SAMPLE), 2].max() - z[0, 2]))
    m = {
        "att_err_max_deg_t_ge_1p2": float(att_err[t >= 1.2].max()),
        "att_err_max_deg_t_ge_2": float(att_err[t >= 2.0].max()),
        "att_err_max_deg_t_ge_3": float(att_err[t >= 3.0].max()),
        "z_err_max_m_t_ge_1p3": float(z_err[t >= 1.3].max()),
        "z_err_max_m_t_ge_2": float(z_err[t >= 2.0].max()),
        "z_err_max_m_t_ge_3": float(z_err[t >= 3.0].max()),
        "t_att_within_1deg_s": first_within(att_err, 1.0),
        "t_z_within_0p1m_s": first_within(z_err, 0.1),
        "peak_angle_deg": float(np.degrees(np.abs(z[:, 3:6]).max())),
        "min_z_m": float(z[:, 2].min()),
        "initial_sag_m": sag,
        "p2_min": float(p2.min()),
        "p2_max": float(p2.max()),
        "p2_final": p2[-1].tolist(),
        "theta1_err_fro_final": float(d1[-1]),
        "theta2_err_fro_final": float(d2[-1]),
        "theta1_err_fro_max": float(d1.max()),
        "theta2_err_fro_max": float(d2.max()),
    }
    return m, xd, p2


def table_deviation(t: np.ndarray, z: np.ndarray) -> dict:
    """Largest deviation from the spec's Scenario A sample table (angles deg, z m)."""
    dev_att = dev_z = 0.0
    for row in SPEC_TABLE_A:
        i = int(np.argmin(np.abs(t - row[0])))
        ang = np.degrees(z[i, 3:6])
        dev_att = max(dev_att, float(np.abs(ang - row[1:4]).max()))
        dev_att = max(dev_att, abs(float(np.degrees(z[i, 16])) - row[5]))
        dev_z = max(dev_z, abs(float(z[i, 2]) - row[4]), abs(float(z[i, 19]) - row[6]))
    return {"table_dev_att_deg": dev_att, "table_dev_z_m": dev_z}


def _figure_3_2(path: Path, t, z, xd, title: str) -> None:
    plt = figure()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    panels = [
        (axes[0, 0], 3, 16, 0, "roll [deg]"),
        (axes[0, 1], 5, 18, 2, "yaw [deg]"),
        (axes[1, 0], 4, 17, 1, "pitch [deg]"),
    ]
    for ax, i_act, i_ref, i_des, label in panels:
        ax.plot(t, np.degrees(xd[:, i_des]), "k:", label="desired")
        ax.plot(t, np.degrees(z[:, i_ref]), "b--", label="reference")
        ax.plot(t, np.degrees(z[:, i_act]), "r-", label="actual")
        ax.set_ylabel(label)
        ax.set_ylim(-20, 40)
        ax.grid(True, alpha=0.3)
    ax = axes[1, 1]
    ax.plot(t, xd[:, 3], "k:", label="desired")
    ax.plot(t, z[:, 19], "b--", label="reference")
    ax.plot(t, z[:, 2], "r-", label="actual")
    ax.set_ylabel("z [m] (NED, up is negative)")
    ax.set_ylim(20, -20)
    ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _example_run(out_dir: Path, adaptive: bool) -> dict:
    t, z, loop, info = run_example(adaptive)
    metrics, xd, p2 = example_metrics(t, z, loop)
    metrics.update(info)
    if not adaptive:
        metrics.update(table_deviation(t, z))
    metrics["convention"] = loop.plant.params.convention
    metrics["k_sz"] = loop.controller.design.k_sz
    cols = {
        "t": t,
        "phi": z[:, 3],
        "theta": z[:, 4],
        "psi": z[:, 5],
        "z": z[:, 2],
        "phi_r": z[:, 16],
        "theta_r": z[:, 17],
        "psi_r": z[:, 18],
        "z_r": z[:, 19],
        "phi_d": xd[:, 0],
        "theta_d": xd[:, 1],
        "psi_d": xd[:, 2],
        "z_d": xd[:, 3],
    }
    cols.update(columns_of("p2_", p2))
    write_csv(out_dir / "trajectory.csv", cols)
    if adaptive:
        crit = {
            "att_err_deg_t_ge_1p2 <= 1": metrics["att_err_max_deg_t_ge_1p2"] <= 1.0,
            "att_err_deg_t_ge_2 <= 0.25": metrics["att_err_max_deg_t_ge_2"] <= 0.25,
            "z_err_m_t_ge_2 <= 0.15": metrics["z_err_max_m_t_ge_2"] <= 0.15,
            "theta1_err <= 200": metrics["theta1_err_fro_max"] <= 200.0,
            "theta2_err <= 1": metrics["theta2_err_fro_max"] <= 1.0,
        }
        title = "Figure 3.2, Scenario B: adaptive (Gamma1 = I8, Gamma2 = 1e-6 I12), convention L"
    else:
        crit = {
            "att_err_deg_t_ge_2 <= 0.1": metrics["att_err_max_deg_t_ge_2"] <= 0.1,
            "att_err_deg_t_ge_3 <= 0.01": metrics["att_err_max_deg_t_ge_3"] <= 0.01,
            "z_err_m_t_ge_2 <= 0.05": metrics["z_err_max_m_t_ge_2"] <= 0.05,
            "table within 0.05 deg / 0.02 m": bool(
                metrics["table_dev_att_deg"] <= 0.05 and metrics["table_dev_z_m"] <= 0.02
            ),
        }
        title = "Figure 3.2, Scenario A: known parameters, convention L"
    # figure-level criteria of docs/ch03-quadrotor.md §5.5 (both scenarios)
    crit["no angle beyond its initial 22.5 deg by > 0.5 deg"] = metrics["peak_angle_deg"] <= 23.0
    crit["initial altitude sag <= 0.1 m"] = metrics["initial_sag_m"] <= 0.1
    crit["overshoot of z_d = -10 m <= 0.3 m"] = metrics["min_z_m"] >= -10.3
    metrics["criteria"] = {k: bool(v) for k, v in crit.items()}
    metrics["passed"] = all(crit.values())
    write_metrics(out_dir / "metrics.json", metrics)
    _figure_3_2(out_dir / "figure.png", t, z, xd, title)
    return metrics


def run_known(out_dir: Path) -> dict:
    """``ch3-quadrotor-known``: Scenario A."""
    return _example_run(Path(out_dir), adaptive=False)


def run_adaptive(out_dir: Path) -> dict:
    """``ch3-quadrotor``: Scenario B."""
    return _example_run(Path(out_dir), adaptive=True)


# ---------------------------------------------------------------------- position tracking
CIRCLE_RADIUS = 5.0
CIRCLE_SPEED = 1.0
CIRCLE_Z = -10.0


def circle_setpoint(t: float) -> Setpoint:
    """Horizontal circle about the origin, radius 5 m at 1 m/s, 10 m up, starting at (5, 0)."""
    w = CIRCLE_SPEED / CIRCLE_RADIUS
    c, s = np.cos(w * t), np.sin(w * t)
    R, V = CIRCLE_RADIUS, CIRCLE_SPEED
    return Setpoint(
        position=np.array([R * c, R * s, CIRCLE_Z]),
        velocity=np.array([-V * s, V * c, 0.0]),
        acceleration=np.array([-V * w * c, -V * w * s, 0.0]),
        yaw=0.0,
    )


def run_circle(horizon: float = 60.0, dt: float | None = None, mass: float = 1.3, inertia=0.8):
    """Fly the circle with the flyable vehicle; returns a dict of sampled arrays and figures."""
    nominal = QuadrotorParams(convention="P")
    cfg = flyable_configuration(nominal) if dt is None else flyable_configuration(nominal, dt=dt)
    truth = perturbed(nominal, mass=mass, inertia=inertia)
    start_sp = circle_setpoint(0.0)
    vehicle = FlyableQuadrotor(cfg, Quadrotor(truth), hover_state(nominal, start_sp.position))
    # "hover": the true vehicle at rest, actuators at the NOMINAL hover thrust it was trimmed for
    n = int(round(horizon / cfg.dt))
    every = max(1, int(round(SAMPLE / cfg.dt)))
    rows, t_s, sp_s, p2_s = [], [], [], []
    limited = fallback = 0
    rate_max = 0.0
    prev = vehicle.p2.copy()
    cmd_lo, cmd_hi = float(prev.min()), float(prev.max())
    rows.append(vehicle.state.copy())
    t_s.append(0.0)
    sp_s.append(start_sp.position)
    p2_s.append(prev.copy())
    start = time.perf_counter()
    for k in range(n):
        info = vehicle.step(circle_setpoint(vehicle.t))
        limited += info.limited
        fallback += info.fallback
        # observed on the controller's own command, before the clamp that removes round-off
        cmd = info.p2 if info.p2_commanded is None else info.p2_commanded
        rate_max = max(rate_max, float(np.abs(cmd - prev).max()) / cfg.dt)
        cmd_lo, cmd_hi = min(cmd_lo, float(cmd.min())), max(cmd_hi, float(cmd.max()))
        prev = info.p2
        if (k + 1) % every == 0:
            rows.append(vehicle.state.copy())
            t_s.append(vehicle.t)
            sp_s.append(circle_setpoint(vehicle.t).position)
            p2_s.append(info.p2.copy())
    wall = time.perf_counter() - start
    return {
        "t": np.array(t_s),
        "z": np.array(rows),
        "pos_d": np.array(sp_s),
        "p2": np.array(p2_s),
        "vehicle": vehicle,
        "wall_s": wall,
        "limited_steps": limited,
        "fallback_steps": fallback,
        "p2_rate_max": rate_max,
        "p2_commanded_range": (cmd_lo, cmd_hi),
        "dt": cfg.dt,
        "truth": truth,
    }


def run_position(out_dir: Path) -> dict:
    """``ch3-quadrotor-position``: perturbed flyable vehicle on the circle, 60 s."""
    out_dir = Path(out_dir)
    res = run_circle()
    t, z, pd, p2 = res["t"], res["z"], res["pos_d"], res["p2"]
    veh = res["vehicle"]
    err = np.linalg.norm(z[:, 0:3] - pd, axis=1)
    herr = np.linalg.norm(z[:, 0:2] - pd[:, 0:2], axis=1)
    ctrl = veh.controller
    th1s, th2s = theta_star(res["truth"], ctrl.design.k_sz)
    xc = z[:, veh.i_ctrl]
    d1 = np.linalg.norm(xc[:, ctrl.i_th1].reshape(-1, 4, 8) - th1s, axis=(1, 2))
    d2 = np.linalg.norm(xc[:, ctrl.i_th2].reshape(-1, 4, 12) - th2s, axis=(1, 2))
    lim = veh.config.limits
    late = t >= 10.0
    m = {
        "dt_s": res["dt"],
        "horizon_s": float(t[-1]),
        "wall_s": res["wall_s"],
        "realtime_factor": float(t[-1] / res["wall_s"]),
        "pos_err_max_m": float(err.max()),
        "pos_err_max_m_t_ge_10": float(err[late].max()),
        "pos_err_rms_m_t_ge_10": float(np.sqrt(np.mean(err[late] ** 2))),
        "horizontal_err_max_m_t_ge_10": float(herr[late].max()),
        "alt_err_max_m_t_ge_10": float(np.abs(z[late, 2] - pd[late, 2]).max()),
        "max_tilt_deg": float(np.degrees(np.abs(z[:, 3:5]).max())),
        "p2_min": res["p2_commanded_range"][0],  # every step, the command before the clamp
        "p2_max": res["p2_commanded_range"][1],
        "p2_bound": lim.p2_max,
        "p2_rate_max_per_s": res["p2_rate_max"],
        "p2_rate_bound_per_s": lim.rate_max,
        "limited_steps": res["limited_steps"],
        "fallback_steps": res["fallback_steps"],
        "theta1_err_fro_max": float(d1.max()),
        "theta2_err_fro_max": float(d2.max()),
        "mass_factor": 1.3,
        "inertia_factor": 0.8,
        "limit_mode": lim.mode,
    }
    crit = {
        "pos_err_m_t_ge_10 <= 0.05": m["pos_err_max_m_t_ge_10"] <= 0.05,
        "p2 in [0, p2_max]": m["p2_min"] >= -1e-9 and m["p2_max"] <= lim.p2_max + 1e-9,
        "p2 rate bound": m["p2_rate_max_per_s"] <= lim.rate_max * (1 + 1e-9),
    }
    m["criteria"] = crit
    m["passed"] = all(crit.values())
    cols = {
        "t": t,
        "x": z[:, 0],
        "y": z[:, 1],
        "z": z[:, 2],
        "x_d": pd[:, 0],
        "y_d": pd[:, 1],
        "z_d": pd[:, 2],
        "phi": z[:, 3],
        "theta": z[:, 4],
        "psi": z[:, 5],
    }
    cols.update(columns_of("p2_", p2))
    write_csv(out_dir / "trajectory.csv", cols)
    write_metrics(out_dir / "metrics.json", m)
    plt = figure()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    ax = axes[0, 0]
    ax.plot(pd[:, 1], pd[:, 0], "k:", label="desired")
    ax.plot(z[:, 1], z[:, 0], "r-", label="actual")
    ax.set_xlabel("y_E [m]")
    ax.set_ylabel("x_N [m]")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title("top view")
    ax = axes[0, 1]
    ax.semilogy(t, np.maximum(err, 1e-6), "r-")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|position error| [m]")
    ax.grid(True, alpha=0.3)
    ax = axes[1, 0]
    ax.plot(t, np.degrees(z[:, 3]), label="roll")
    ax.plot(t, np.degrees(z[:, 4]), label="pitch")
    ax.plot(t, np.degrees(z[:, 5]), label="yaw")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("attitude [deg]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    ax = axes[1, 1]
    ax.plot(t, p2)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhline(lim.p2_max, color="k", lw=0.8, ls="--")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("p2 = PWM^2")
    ax.grid(True, alpha=0.3)
    fig.suptitle("Flyable quadrotor (+30 % mass, -20 % inertia) on a 5 m circle at 1 m/s")
    fig.tight_layout()
    fig.savefig(out_dir / "figure.png", dpi=110)
    plt.close(fig)
    return m


EXAMPLES = {
    "ch3-quadrotor": Example(
        run=run_adaptive, title="Figure 3.2: adaptive quadrotor attitude/altitude (Scenario B)"
    ),
    "ch3-quadrotor-known": Example(
        run=run_known, title="Figure 3.2 with known parameters (Scenario A)"
    ),
    "ch3-quadrotor-position": Example(
        run=run_position,
        title="Extension: flyable quadrotor on a circle, PWM limits, 30% mass error",
    ),
}
