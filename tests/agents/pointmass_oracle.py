"""The numpy form of ``PointMassMover.step`` (plant + Theorem 2.4.1 compensator + Chapter 7
observer, RK4), kept only as the test oracle of :mod:`refswarm.agents.pointmass_tick`.

The methods are the ones the compiled tick replaced, unchanged; the compensator is evaluated
by the numpy oracle of its right-hand side (``compensator_oracle.evaluate``).
"""

from __future__ import annotations

import numpy as np

from refswarm.agents.control.design import desired_reference_input
from refswarm.agents.control.saturation import rk4_overshoot_bound
from refswarm.agents.vehicle_kinds import PointMassMover, Setpoint
from tests.agents.control.compensator_oracle import evaluate as _evaluate


class OraclePointMassMover(PointMassMover):
    """``PointMassMover`` stepped by the numpy code."""

    def _ctrl_derivative(self, xc, x, r_d):
        return _evaluate(self.ctrl, 0.0, xc, x, r_d)[0]

    def _rhs(self, t: float, z: np.ndarray, r_d: np.ndarray) -> np.ndarray:
        if self.observer is not None:
            return self._rhs_position_only(t, z, r_d)
        n = self.n
        x, xc = z[:n].copy(), z[n:]
        x[: self.dim] -= self.anchor
        out = np.empty_like(z)
        out[:n] = self.plant.derivative(t, z[:n], self.ctrl.output(xc))
        out[n:] = self._ctrl_derivative(xc, x, r_d)
        return out

    def _rhs_position_only(self, t: float, z: np.ndarray, r_d: np.ndarray) -> np.ndarray:
        n, d, nc, nf = self.n, self.dim, self.n_ctrl, self.n_filt
        xc = z[n:nc]
        y = self.y
        out = np.empty_like(z)
        if nf:
            out[nc : nc + nf] = self.sensor.filter.derivative(z[nc : nc + nf], y)
            y = z[nc : nc + d]
        s = z[nc + nf :]
        ds, _ = self.observer.evaluate(t, s, y)
        out[nc + nf :] = ds
        x = np.concatenate([self.y - self.anchor, s[d : 2 * d]])
        out[:n] = self.plant.derivative(t, z[:n], self.ctrl.output(xc))
        out[n:nc] = self._ctrl_derivative(xc, x, r_d)
        return out

    def step(self, sp: Setpoint, dt_ref: float, end: Setpoint | None = None) -> None:
        """Advance one tick tracking ``sp`` (the setpoint at the start of the tick, held)."""
        if self.observer is not None:  # one (quantised, noisy) position sample per tick
            self.y = self.sensor.measure(self.z[: self.dim])
        if np.max(np.abs(self._sensed_position() - self.anchor)) > self.anchor_radius:
            self._reanchor()
        xd = np.concatenate([sp.p - self.anchor, sp.v])
        dxd = np.concatenate([sp.v, sp.a])
        ddxd = np.concatenate([sp.a, sp.j])
        _, r_d = desired_reference_input(self.ref, xd, dxd, ddxd)
        h = dt_ref / self.substeps
        lim = self.limits
        for _ in range(self.substeps):
            u_before = self.control().copy()
            z = self.z
            k1 = self._rhs(0.0, z, r_d)
            k2 = self._rhs(0.0, z + 0.5 * h * k1, r_d)
            k3 = self._rhs(0.0, z + 0.5 * h * k2, r_d)
            k4 = self._rhs(0.0, z + h * k3, r_d)
            z = z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            u_own = z[self._u].copy()  # the compensator's own command, before the clamp
            self.ctrl.post_step(
                z[self.n : self.n_ctrl] if self.observer is not None else z[self.n :]
            )
            if not np.all(np.isfinite(z)):
                raise FloatingPointError("point-mass closed loop diverged")
            self.z = z
            # Observed on the command before the clamp: RK4 over sigma* may overshoot u_max by
            # at most h du_max / 2 (rk4_overshoot_bound); more, or a step beyond the rate box,
            # is a violation of Theorem 2.4.1's limits.
            move = float(np.max(np.abs(u_own - z[self._u])))
            self.clamp_max = max(self.clamp_max, move)
            if move > rk4_overshoot_bound(h, lim.du_max) * (1 + 1e-9) + 1e-12 or np.any(
                np.abs(u_own - u_before) > lim.du_max * h * (1 + 1e-9) + 1e-12
            ):
                self.saturation_violations += 1
