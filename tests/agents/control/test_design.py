"""Riccati design (2.6)-(2.7) and the printed P, K of Examples 2.5.1-2.5.3 (docs/ch02-saturation.md §6.1 D1-D2)."""

import numpy as np
import pytest

from refswarm.agents.control.compensator import (
    AdaptiveCompensator,
    CompensatorDesign,
    CompensatorInitial,
    CompensatorLimits,
)
from refswarm.agents.control.design import DesignError, ReferenceModel, care_residual, lqr_gain
from refswarm.missions.reproduce.ch2_setups import SPACECRAFT_AR

EXAMPLES = {
    "2.5.1": (np.array([[0.0, 1.0], [-4.0, -1.6]]), np.array([[0.0], [4.0]]), np.eye(2), np.eye(1)),
    "2.5.1-printed": (
        np.array([[0.0, 1.0], [-4.0, -1.68]]),
        np.array([[0.0], [4.0]]),
        np.eye(2),
        np.eye(1),
    ),
    "2.5.2": (SPACECRAFT_AR, np.eye(3), np.eye(3), 0.1 * np.eye(3)),
    "2.5.3": (np.array([[-6.0]]), np.array([[6.0]]), np.array([[5.0]]), np.array([[0.1]])),
}


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_care_solution_is_stabilising(name):
    Ar, Br, R1, R2 = EXAMPLES[name]
    P, K = lqr_gain(Ar, Br, R1, R2)
    assert care_residual(Ar, Br, R1, R2, P) < 1e-9
    assert np.min(np.linalg.eigvalsh(P)) > 0
    assert np.max(np.linalg.eigvals(Ar + Br @ K).real) < 0
    assert np.allclose(K, -np.linalg.solve(R2, Br.T @ P), atol=1e-12)


def test_printed_values_reproduced_to_four_decimals():
    P, K = lqr_gain(*EXAMPLES["2.5.1-printed"])
    assert np.array_equal(np.round(P, 4), [[1.2434, 0.1036], [0.1036, 0.1891]])
    assert np.array_equal(np.round(K, 4), [[-0.4142, -0.7562]])
    # the printed theta_ref = [-4, -1.6] gives other digits (flag F14)
    P, K = lqr_gain(*EXAMPLES["2.5.1"])
    assert np.array_equal(np.round(P, 4), [[1.2535, 0.1036], [0.1036, 0.1923]])
    assert np.array_equal(np.round(K, 4), [[-0.4142, -0.7692]])
    P, K = lqr_gain(*EXAMPLES["2.5.2"])
    printed = [[0.3738, 0.1340, -0.0369], [0.1340, 0.4401, -0.0359], [-0.0369, -0.0359, 0.0709]]
    assert np.array_equal(np.round(P, 4), printed)
    assert np.allclose(K, -10 * P, atol=1e-12)
    P, K = lqr_gain(*EXAMPLES["2.5.3"])
    assert round(P[0, 0], 4) == 0.1024 and round(K[0, 0], 4) == -6.1414


def _design(**overrides):
    args = dict(
        reference=ReferenceModel(np.array([[-6.0]]), np.array([[6.0]]), 0.1),
        regressor=lambda x: x,
        jacobian=lambda x: np.eye(1),
        s=1,
    )
    args.update(overrides)
    return CompensatorDesign(**args)


def test_non_hurwitz_reference_model_is_refused():
    with pytest.raises(DesignError, match="Hurwitz"):
        ReferenceModel(np.array([[0.0, 1.0], [1.0, -1.0]]), np.array([[0.0], [1.0]]))


@pytest.mark.parametrize(
    "overrides, message",
    [
        (dict(Gamma1=np.eye(2)), "Gamma1 must be 3x3"),
        (dict(Ku=-1.0), "K_u must be positive definite"),
        (dict(Lambda=np.zeros((1, 1))), "Lambda must be nonsingular"),
        (dict(R1=np.eye(2)), "R1 must be 1x1"),
        (dict(k_lambda=0.0), "k_lambda must be positive"),
    ],
)
def test_wrong_gains_raise_a_clear_error(overrides, message):
    with pytest.raises(DesignError, match=message):
        _design(**overrides)


def test_wrong_initial_estimates_and_limits_raise_a_clear_error():
    design = _design()
    good = dict(xr1=[0.0], xr2=[0.0], u=[0.0], Theta1=np.zeros((1, 3)), Theta_r=[[1.0]])
    AdaptiveCompensator(design, CompensatorInitial(**good))
    with pytest.raises(DesignError, match="Theta1\\(0\\) must be 1x3"):
        AdaptiveCompensator(design, CompensatorInitial(**dict(good, Theta1=np.zeros((1, 4)))))
    with pytest.raises(DesignError, match="u_max"):
        AdaptiveCompensator(
            design, CompensatorInitial(**dict(good, u=[2.0])), CompensatorLimits(1.0, 1.0)
        )
    with pytest.raises(DesignError, match="positive"):
        CompensatorLimits(0.0, 1.0)
    with pytest.raises(DesignError, match="variant"):
        AdaptiveCompensator(design, CompensatorInitial(**good), variant="V9")
