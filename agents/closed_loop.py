"""A plant and a dynamic controller wired together: the smallest diagram refswarm simulates.

The closed-loop state is ``z = [x (plant), x_c (controller)]``; the controller reads the plant
state and a desired reference input ``r_d(t)`` and outputs ``u``; the plant never shows its true
parameters to the controller.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from refswarm.dynamics.integrate import Trajectory, simulate


class Plant(Protocol):
    n_states: int
    n_inputs: int

    def derivative(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...


class DynamicController(Protocol):
    n_states: int

    def initial_state(self) -> np.ndarray: ...

    def output(self, xc: np.ndarray) -> np.ndarray: ...

    def evaluate(self, t: float, xc: np.ndarray, x: np.ndarray, r_d: np.ndarray): ...

    def derivative(self, t: float, xc: np.ndarray, x: np.ndarray, r_d: np.ndarray): ...

    def post_step(self, xc: np.ndarray) -> np.ndarray: ...


class ClosedLoop:
    """Plant + controller + desired reference input, advanced by fixed-step RK4."""

    def __init__(
        self,
        plant: Plant,
        controller: DynamicController,
        r_d: Callable[[float], np.ndarray],
        x0: np.ndarray,
    ) -> None:
        self.plant = plant
        self.controller = controller
        self.r_d = r_d
        self.n = plant.n_states
        self.z0 = np.concatenate([np.asarray(x0, dtype=float), controller.initial_state()])
        self._last: tuple[float, np.ndarray, dict] | None = None

    def rhs(self, t: float, z: np.ndarray) -> np.ndarray:
        n = self.n
        x = z[:n]
        xc = z[n:]
        ctrl = self.controller
        dz = np.empty_like(z)
        dz[n:], out = ctrl.evaluate(t, xc, x, self.r_d(t))
        u = out["u"] if "u" in out else ctrl.output(xc)  # static laws output u(x, r)
        dz[:n] = self.plant.derivative(t, x, u)
        self._last = (t, z, out)
        return dz

    def post_step(self, t: float, z: np.ndarray) -> np.ndarray:
        self.controller.post_step(z[self.n :])
        return z

    def observe(self, t: float, z: np.ndarray) -> dict[str, np.ndarray]:
        x = z[: self.n]
        xc = z[self.n :]
        last = self._last
        if last is not None and last[0] == t and last[1] is z:
            out = dict(last[2])  # outputs of the first RK4 stage at (t, z)
        else:
            out = dict(self.controller.evaluate(t, xc, x, self.r_d(t))[1])
        if "u" not in out:
            out["u"] = self.controller.output(xc).copy()
        return out

    def run(
        self, t_final: float, h: float, every: int = 1, stop_on_divergence: bool = False
    ) -> Trajectory:
        """Simulate from ``z0`` over ``[0, t_final]``; outputs are logged at every sample."""
        return simulate(
            self.rhs,
            self.z0,
            t_final,
            h,
            post_step=self.post_step,
            observe=self.observe,
            every=every,
            stop_on_divergence=stop_on_divergence,
        )
