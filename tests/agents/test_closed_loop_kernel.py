"""The compiled Example 2.5.2 loop against ClosedLoop.run (numpy compensator oracle inside)."""

import numpy as np
import pytest

from refswarm.agents.closed_loop_kernel import run_spacecraft
from refswarm.missions.reproduce import ch2_setups as setups
from tests.agents.control.compensator_oracle import evaluate as oracle_evaluate


@pytest.mark.parametrize("saturated", [True, False])
def test_compiled_spacecraft_loop_matches_the_python_loop(saturated, monkeypatch):
    s = setups.spacecraft(saturated)
    ctrl = s.controller
    monkeypatch.setattr(ctrl, "evaluate", lambda t, xc, x, r: oracle_evaluate(ctrl, t, xc, x, r))
    traj = s.closed_loop().run(3.0, 5e-3, every=600)
    z = run_spacecraft(s, 5e-3, horizon=3.0)
    ref = traj.x[-1]
    assert np.max(np.abs(z - ref) / np.maximum(1.0, np.abs(ref))) < 1e-12
    if saturated:  # the amplitude bound holds on the projected control
        assert np.max(np.abs(z[9:12])) <= 1.0
