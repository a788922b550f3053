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


def test_compiled_dormand_prince_loop_is_as_accurate_as_solve_ivp_with_its_steps():
    """The compiled Dormand-Prince 5(4) loop on the same projected right-hand side as
    ``solve_ivp(RK45)`` (SciPy's error control): no more error against a tight DOP853
    reference, and about SciPy's number of evaluations (5 s of Example 2.5.2, saturated)."""
    from scipy.integrate import solve_ivp

    from refswarm.agents.closed_loop_kernel import run_spacecraft_adaptive

    horizon = 5.0
    loop = setups.spacecraft(True).closed_loop()
    u = slice(loop.n + loop.controller.slices["u"].start, loop.n + loop.controller.slices["u"].stop)

    def projected(z):
        z = z.copy()
        z[u] = np.clip(z[u], -1.0, 1.0)
        return z

    def rhs(t, z):
        return loop.rhs(t, projected(z))

    def ivp(method, rtol, atol):
        sol = solve_ivp(rhs, (0.0, horizon), loop.z0, method=method, rtol=rtol, atol=atol)
        assert sol.success
        return projected(sol.y[:, -1]), sol.nfev

    ref, _ = ivp("DOP853", 1e-10, 1e-12)
    z_ivp, nfev_ivp = ivp("RK45", 1e-6, 1e-9)
    z, counts = run_spacecraft_adaptive(setups.spacecraft(True), 1e-6, 1e-9, horizon=horizon)
    err_ivp = np.max(np.abs(z_ivp - ref))
    err = np.max(np.abs(z - ref))
    assert err <= err_ivp, (err, err_ivp)  # measured 2.0e-4 vs 4.2e-4
    assert 0.85 <= counts["nfev"] / nfev_ivp <= 1.15, (counts, nfev_ivp)  # 1196 vs 1298
    assert np.max(np.abs(z[u])) <= 1.0
    z8, _ = run_spacecraft_adaptive(setups.spacecraft(True), 1e-8, 1e-11, horizon=horizon)
    assert np.max(np.abs(z8 - ref)) < 0.05 * err  # it converges with the tolerance
