"""Example 2.5.3's comparison baseline: the µ-modification of [33] on the scalar plant (2.79).

``run_mu_modification(du_max)`` simulates the controller of
:mod:`refswarm.agents.control.mu_modification` on plant (2.79) with
``x_d(t) = 0.7 (sin 2t + sin 0.4t)``, ``u_max = 0.94``, 50 s, fixed-step RK4 at ``h = 1e-3``:

* ``du_max = inf`` (Fig. 2.11): the plant receives ``u = u_max sat(u_c/u_max)`` directly (the
  actuator the method is designed for); ``du`` is the central difference of the per-step ``u``
  (``numpy.gradient``), since ``u`` is then an algebraic signal.
* finite ``du_max`` (Fig. 2.12): the plant receives the state ``u_a`` of a
  :class:`~refswarm.agents.control.mu_modification.RateLimitedActuator` driven by
  ``u_max sat(u_c/u_max)``; ``du`` is its rate, evaluated at every sample, so
  ``|du| <= du_max`` holds exactly.  The controller is not told (module docstring of
  :mod:`refswarm.agents.control.mu_modification`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from refswarm.agents.control.mu_modification import (
    MuModController,
    MuModDesign,
    MuModInitial,
    RateLimitedActuator,
    example_design,
    sat,
)
from refswarm.dynamics.integrate import SimulationDiverged, simulate
from refswarm.dynamics.scalar_plant import ScalarPlant

U_MAX = 0.94
HORIZON = 50.0


def desired(t: float) -> tuple[float, float]:
    """``x_d(t) = 0.7 (sin 2t + sin 0.4t)`` and its derivative."""
    return (
        0.7 * (math.sin(2.0 * t) + math.sin(0.4 * t)),
        0.7 * (2.0 * math.cos(2.0 * t) + 0.4 * math.cos(0.4 * t)),
    )


@dataclass
class MuRun:
    """Samples of one µ-modification run (one row per step, ``t`` from 0 to the horizon)."""

    t: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    u: np.ndarray
    du: np.ndarray
    x_ref: np.ndarray
    v: np.ndarray
    u_c: np.ndarray
    estimates: np.ndarray  # (k, 2 + s + 1): kx, kr, theta, ku
    du_max: float
    diverged: SimulationDiverged | None = None

    def rms_error(self, t0: float = 10.0, t1: float = HORIZON) -> float:
        """RMS of ``x - x_d`` over ``[t0, t1]`` (samples in the window)."""
        w = (self.t >= t0 - 1e-12) & (self.t <= t1 + 1e-12)
        return float(np.sqrt(np.mean((self.x[w] - self.x_d[w]) ** 2)))


def run_mu_modification(
    du_max: float = math.inf,
    *,
    u_max: float = U_MAX,
    horizon: float = HORIZON,
    h: float = 1e-3,
    design: MuModDesign | None = None,
    initial: MuModInitial | None = None,
    measured_deficit: bool = False,
    actuator_bandwidth: float = 200.0,
    plant: ScalarPlant | None = None,
) -> MuRun:
    """Simulate the µ-modification on Example 2.5.3; see the module docstring.

    Parameters
    ----------
    du_max : float
        Rate limit imposed on the actuator (``inf``: none, the static saturation of (M4)).
    measured_deficit : bool
        Use the measured actuator position in the deficit (not the source's method; rate-limited
        runs only).
    """
    plant = plant or ScalarPlant()
    design = design or example_design(u_max)
    ctrl = MuModController(design, initial)
    nc = ctrl.n_states
    rate_limited = math.isfinite(du_max)
    act = RateLimitedActuator(du_max, actuator_bandwidth) if rate_limited else None
    x0 = 0.0
    z0 = np.concatenate([[x0], ctrl.initial_state(), [0.0] if rate_limited else []])
    a_r = design.a_ref
    b_r = design.b_ref

    plant_rate = plant.rate

    def signals(t: float, z: np.ndarray, dz: np.ndarray) -> tuple[float, float, float, float]:
        x = z[0]
        xd, dxd = desired(t)
        r = (dxd - a_r * xd) / b_r
        if rate_limited:
            u_a = z[1 + nc]
            v, u_c, u_model = ctrl.derivative_into(
                dz[1 : 1 + nc], z[1 : 1 + nc], x, r, u_a if measured_deficit else None
            )
            du = act.rate(u_a, u_model)
            dz[1 + nc] = du
            u = u_a
        else:
            v, u_c, u = ctrl.derivative_into(dz[1 : 1 + nc], z[1 : 1 + nc], x, r)
            du = math.nan
        dz[0] = plant_rate(x, u)
        return v, u_c, u, du

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        dz = np.empty_like(z)
        signals(t, z, dz)
        return dz

    def post_step(t: float, z: np.ndarray) -> np.ndarray:
        if rate_limited:
            z[1 + nc] = sat(z[1 + nc], u_max)
        return z

    def observe(t: float, z: np.ndarray) -> dict[str, np.ndarray]:
        dz = np.empty_like(z)
        v, u_c, u, du = signals(t, z, dz)
        return {"v": v, "u_c": u_c, "u": u, "du": du, "x_d": desired(t)[0]}

    traj = simulate(
        rhs, z0, horizon, h, post_step=post_step, observe=observe, stop_on_divergence=True
    )
    out = traj.outputs
    u = out["u"][:, 0]
    du = out["du"][:, 0]
    if not rate_limited:
        du = np.gradient(u, traj.t) if u.size > 1 else np.zeros_like(u)
    return MuRun(
        t=traj.t,
        x=traj.x[:, 0],
        x_d=out["x_d"][:, 0],
        u=u,
        du=du,
        x_ref=traj.x[:, 1],
        v=out["v"][:, 0],
        u_c=out["u_c"][:, 0],
        estimates=traj.x[:, 2 : 1 + nc],
        du_max=du_max,
        diverged=traj.diverged,
    )


def main() -> None:  # pragma: no cover - a quick look from the shell
    for du_max in (math.inf, 3.0):
        run = run_mu_modification(du_max)
        print(
            f"du_max={du_max}: RMS[10,50]={run.rms_error():.4f}"
            f" max|u|={np.max(np.abs(run.u)):.4f} max|du|={np.max(np.abs(run.du)):.3f}"
            f" sat-frac={np.mean(np.abs(run.u) >= U_MAX - 1e-9):.3f}"
        )


if __name__ == "__main__":  # pragma: no cover
    main()
