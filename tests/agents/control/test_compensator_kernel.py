"""The compiled Theorem 2.3.1 / 2.4.1 right-hand side against its numpy oracle (1e-12 relative)."""

import numpy as np
import pytest

from refswarm.agents.control.compensator import AdaptiveCompensator, CompensatorLimits
from refswarm.agents.vehicle_kinds import PointMassMover
from refswarm.missions.reproduce import ch2_setups as setups
from tests.agents.control.compensator_oracle import evaluate as oracle_evaluate

RNG = np.random.default_rng(12)
KEYS = ("e", "e_u", "u_d", "r", "du_star", "du", "sigma")


def _pointmass(dim: int, variant: str, limits: bool) -> AdaptiveCompensator:
    mv = PointMassMover(dim, np.zeros(dim), np.zeros(dim), {})
    c = mv.ctrl
    lim = CompensatorLimits(2.0, 5.0) if limits else CompensatorLimits()
    return AdaptiveCompensator(
        c.design, _initial(c), lim if variant != "V0" else None, variant=variant
    )


def _initial(c):
    from refswarm.agents.control.compensator import CompensatorInitial

    z = c.unpack(c.initial_state())
    return CompensatorInitial(
        xr1=z["xr1"], xr2=z["xr2"], u=np.zeros(c.m), Theta1=z["Theta1"],
        Theta_r=z["Theta_r"], Theta2=z["Theta2"], Theta3=z["Theta3"],
    )  # fmt: skip


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def _compare(ctrl: AdaptiveCompensator, cases: int = 40) -> int:
    """Random states around the initial one; returns how many cases had a limit active."""
    x0 = ctrl.initial_state()
    u_max = ctrl.limits.u_max
    limited = 0
    for _ in range(cases):
        xc = x0 + RNG.normal(0.0, 0.5, x0.size) * np.maximum(1.0, np.abs(x0))
        u = ctrl.slices["u"]
        if np.isfinite(u_max):  # put some controls on the bound, pushing outward or not
            on = RNG.random(ctrl.m) < 0.4
            xc[u] = np.where(
                on, np.sign(RNG.normal(size=ctrl.m)) * u_max, xc[u].clip(-u_max, u_max)
            )
        x = RNG.normal(0.0, 2.0, ctrl.n)
        r_d = RNG.normal(0.0, 3.0, ctrl.m)
        dxc, out = ctrl.evaluate(0.0, xc, x, r_d)
        dxc_o, out_o = oracle_evaluate(ctrl, 0.0, xc, x, r_d)
        assert _rel(dxc, dxc_o) < 1e-12
        for k in KEYS:
            assert _rel(out[k], out_o[k]) < 1e-12, k
        limited += bool(np.any(out_o["sigma"] != 1.0))
    return limited


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize(
    "variant,limits", [("V0", False), ("V1", False), ("V1", True), ("V2", True)]
)
def test_pointmass_compensator_kernel_matches_the_numpy_oracle(dim, variant, limits):
    limited = _compare(_pointmass(dim, variant, limits))
    if limits:
        assert limited > 5  # the limiting branch and the exact inverse (2.73) were exercised


@pytest.mark.parametrize("name", ["lienard", "spacecraft", "scalar"])
def test_ch2_compensators_kernel_matches_the_numpy_oracle(name):
    s = {
        "lienard": lambda: setups.lienard("D"),
        "spacecraft": lambda: setups.spacecraft(True),
        "scalar": lambda: setups.scalar(3.0),
    }[name]()
    _compare(s.controller, 25)


def test_kernel_with_a_general_lambda_matches_the_numpy_oracle():
    import dataclasses

    c = _pointmass(3, "V1", True)
    lam = np.eye(3) + 0.3 * RNG.normal(size=(3, 3))
    design = dataclasses.replace(c.design, Lambda=lam)
    ctrl = AdaptiveCompensator(design, _initial(c), c.limits, variant="V1")
    assert not ctrl._Lam_is_identity
    assert _compare(ctrl) > 5
