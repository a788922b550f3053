"""The Python form of ``AuvMover.step`` (RK4 over ``MarineLoop.rhs`` with the Section 6.4 law),
kept only as the test oracle of :mod:`refswarm.agents.auv_tick`."""

from __future__ import annotations

import numpy as np

from refswarm.agents.auv_kind import TAU_TOL, AuvMover
from refswarm.agents.vehicle_kinds import Setpoint
from refswarm.dynamics.integrate import rk4_step


class OracleAuvMover(AuvMover):
    """``AuvMover`` stepped by the Python code."""

    def step(self, sp: Setpoint, dt_ref: float, end: Setpoint | None = None) -> None:
        """Advance one tick tracking ``sp`` (zero-order hold of p, v, a)."""
        self._held = (
            float(sp.p[0]),
            float(sp.p[1]),
            float(sp.v[0]),
            float(sp.v[1]),
            float(sp.a[0]),
            float(sp.a[1]),
        )
        h = dt_ref / self.substeps
        z = self.z
        law = self._law
        for _ in range(self.substeps):
            law.excess = -1.0
            z = rk4_step(self.loop.rhs, 0.0, z, h)
            if not np.all(np.isfinite(z)):
                raise FloatingPointError("auv closed loop diverged")
            self.tau_excess_max = max(self.tau_excess_max, law.excess)
            self.saturation_violations += law.excess > TAU_TOL
        self.z = z
        self._tau = None
