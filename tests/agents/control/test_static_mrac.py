"""Theorem 2.2.2 (static adaptive law) on the Lienard plant of Example 2.5.1."""

import numpy as np

from refswarm.agents.closed_loop import ClosedLoop
from refswarm.agents.control.static_mrac import StaticAdaptiveLaw
from refswarm.missions.reproduce import ch2_setups as setups


def _law(case):
    s = setups.lienard(case)
    ctrl = s.controller
    z = ctrl.unpack(ctrl.initial_state())
    init = setups.CompensatorInitial(
        xr1=z["xr1"], xr2=z["xr2"], u=z["u"], Theta1=z["Theta1"], Theta_r=z["Theta_r"]
    )
    return s, StaticAdaptiveLaw(ctrl.design, init)


def test_regulation_with_decreasing_lyapunov_function():
    s, law = _law("A")
    loop = ClosedLoop(s.plant, law, lambda t: np.zeros(1), s.x0)
    traj = loop.run(15.0, 1e-3, every=10)
    x = traj.x[:, :2]
    V = np.array([law.lyapunov(z[2:], z[:2], s.true) for z in traj.x])
    assert np.max(np.diff(V)) <= 1e-9  # (2.22)
    assert np.max(np.abs(x[-1])) < 1e-3


def test_tracking_with_the_static_reference_inversion():
    s, law = _law("C")
    ref = law.design.reference
    Bp = np.linalg.pinv(ref.Br)

    def r(t):  # x_d solves (2.2) with r = B_r^+ (dx_d - A_r x_d)
        xd, dxd, _ = s.desired(t)
        return Bp @ (dxd - ref.Ar @ xd)

    traj = ClosedLoop(s.plant, law, r, s.x0).run(15.0, 1e-3, every=10)
    t = traj.t
    err = np.max(np.abs(traj.x[:, :2] - s.desired(t)[0]), axis=1)
    assert np.max(err[t >= 10.0]) < 0.05
