"""The compiled ``auv`` tick against the Python step it replaced (1e-12 relative per tick)."""

import numpy as np
import pytest

from refswarm.agents.auv_kind import AuvMover
from refswarm.agents.vehicle_kinds import Setpoint
from tests.agents.auv_oracle import OracleAuvMover

CASES = {
    "default": {"seed": 1},
    "tight limits": {"seed": 2, "tau1_max": 4.0, "tau2_max": 1.5},
    "substeps": {"seed": 3, "substeps": 2, "perturbation": 0.0},
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_auv_tick_matches_the_python_step(case):
    rng = np.random.default_rng(7)
    p0, v0 = np.array([1.0, -2.0]), np.array([0.8, 0.3])
    new = AuvMover(2, p0.copy(), v0.copy(), dict(CASES[case]))
    old = OracleAuvMover(2, p0.copy(), v0.copy(), dict(CASES[case]))
    worst, saturated = 0.0, 0
    for k in range(150):
        old.z = new.z.copy()  # same state at every tick
        old.tau_excess_max, old.saturation_violations = (
            new.tau_excess_max,
            new.saturation_violations,
        )
        t = 0.01 * k
        p = (
            p0
            + v0 * t
            + np.array([np.sin(t), 0.5 * t * t])
            + 0.3 * rng.normal(size=2) * (k % 25 == 0)
        )
        sp = Setpoint(p, v0 + np.array([np.cos(t), t]), np.array([-np.sin(t), 1.0]), np.zeros(2))
        new.step(sp, 0.01, sp)
        old.step(sp, 0.01, sp)
        worst = max(worst, float(np.max(np.abs(new.z - old.z) / np.maximum(1.0, np.abs(old.z)))))
        tau_new, tau_old = new.control(), old.control()
        assert np.max(np.abs(tau_new - tau_old)) <= 1e-12 * max(1.0, np.max(np.abs(tau_old)))
        assert new.saturation_violations == old.saturation_violations
        assert abs(new.tau_excess_max - old.tau_excess_max) <= 1e-12
        saturated += bool(abs(tau_old[0]) >= new._lp[8] or abs(tau_old[1]) >= new._lp[9])
    assert worst < 1e-12
    if case == "tight limits":
        assert saturated > 10  # the saturation and the reshaped reference input were exercised
