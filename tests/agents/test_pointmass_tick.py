"""The compiled point-mass tick against the numpy step it replaced (1e-12 relative per tick)."""

import numpy as np
import pytest

from refswarm.agents.vehicle_kinds import PointMassMover, Setpoint
from tests.agents.pointmass_oracle import OraclePointMassMover

CASES = {
    "full state": {},
    "full state, tight limits": {"u_max": 1.5, "du_max": 6.0, "true_mass": 3.0},
    "no limits": {"u_max": float("inf"), "du_max": float("inf")},
    "position only": {"position_only": 1},
    "position only, filter, tight limits": {
        "position_only": 1, "position_filter_wn": 20.0, "u_max": 2.0, "du_max": 8.0,
    },
    "substeps": {"substeps": 3, "anchor_radius": 0.5},
}  # fmt: skip


def _setpoint(k: int, dim: int, rng, rough: float, amp: float = 3.0) -> Setpoint:
    """A circle-like setpoint; ``rough`` scales jumps and a random jerk (they drive the limits:
    without limits RK4 at 10 ms diverges under them, in the numpy form as well)."""
    t = 0.01 * k
    w = np.arange(1, dim + 1) * 0.7
    p = amp * np.sin(w * t) + 0.5 * rough * rng.normal(size=dim) * (k % 17 == 0)
    j = rough * rng.normal(size=dim)
    return Setpoint(p, amp * w * np.cos(w * t), -amp * w * w * np.sin(w * t), j)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_tick_matches_the_numpy_step(dim, case):
    rng = np.random.default_rng(dim)
    p0, v0 = rng.normal(size=dim), rng.normal(size=dim)
    if case == "no limits":  # start near the setpoint: unlimited, the step response is too stiff
        sp0 = _setpoint(0, dim, rng, 0.0, 0.5)
        p0, v0 = sp0.p + 0.1, sp0.v
    new = PointMassMover(dim, p0.copy(), v0.copy(), dict(CASES[case]))
    old = OraclePointMassMover(dim, p0.copy(), v0.copy(), dict(CASES[case]))
    worst = 0.0
    for k in range(120):
        old.z, old.anchor = new.z.copy(), new.anchor.copy()  # same state at every tick
        old.saturation_violations, old.clamp_max = new.saturation_violations, new.clamp_max
        smooth = case == "no limits"
        sp = _setpoint(k, dim, rng, 0.0 if smooth else 1.0, 0.5 if smooth else 3.0)
        new.step(sp, 0.01, sp)
        old.step(sp, 0.01, sp)
        worst = max(worst, float(np.max(np.abs(new.z - old.z) / np.maximum(1.0, np.abs(old.z)))))
        assert np.array_equal(new.anchor, old.anchor)
        assert new.saturation_violations == old.saturation_violations
        assert new.reanchors == old.reanchors
    assert worst < 1e-12
    assert abs(new.clamp_max - old.clamp_max) <= 1e-12
    if "tight" in case:
        assert np.max(np.abs(new.control())) == pytest.approx(CASES[case]["u_max"])
