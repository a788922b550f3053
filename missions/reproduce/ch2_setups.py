"""The printed data of Examples 2.5.1-2.5.3 as ready-to-run closed loops (docs/ch02-saturation.md §4, §8).

Gains the dissertation does not print are the spec's PROPOSALS (flag F16), marked below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from refswarm.agents.closed_loop import ClosedLoop
from refswarm.agents.control.compensator import (
    AdaptiveCompensator,
    CompensatorDesign,
    CompensatorInitial,
    CompensatorLimits,
    TrueParameters,
)
from refswarm.agents.control.design import ExactInversion, ReferenceModel
from refswarm.dynamics.lienard import Lienard, lienard_regressor, lienard_regressor_jacobian
from refswarm.dynamics.scalar_plant import ScalarPlant, scalar_regressor, scalar_regressor_jacobian
from refswarm.dynamics.spacecraft import (
    Spacecraft,
    gyroscopic_matrix,
    spacecraft_regressor,
    spacecraft_regressor_jacobian,
)

INF = np.inf


@dataclass(frozen=True)
class DesiredTrajectory:
    """``x_d(t)`` with its first two derivatives, as a function of time (vectorised)."""

    kind: str  # "zero", "lienard_sine", "scalar_two_sines"
    n: int

    def __call__(self, t):
        if np.ndim(t) == 0:
            return self._sample(float(t))
        t = np.asarray(t, dtype=float)
        if self.kind == "zero":
            z = np.zeros(t.shape + (self.n,))
            return z, z, z
        if self.kind == "lienard_sine":
            w = np.pi / 5.0
            s, c = np.sin(w * t), np.cos(w * t)
            xd = np.stack([s, w * c], axis=-1)
            dxd = np.stack([w * c, -w * w * s], axis=-1)
            ddxd = np.stack([-w * w * s, -(w**3) * c], axis=-1)
            return xd, dxd, ddxd
        if self.kind == "scalar_two_sines":
            xd = 0.7 * (np.sin(2 * t) + np.sin(0.4 * t))
            dxd = 0.7 * (2 * np.cos(2 * t) + 0.4 * np.cos(0.4 * t))
            ddxd = 0.7 * (-4 * np.sin(2 * t) - 0.16 * np.sin(0.4 * t))
            return xd[..., None], dxd[..., None], ddxd[..., None]
        raise ValueError(self.kind)

    def _sample(self, t: float):
        if self.kind == "lienard_sine":
            w = np.pi / 5.0
            s, c = math.sin(w * t), math.cos(w * t)
            return (
                np.array([s, w * c]),
                np.array([w * c, -w * w * s]),
                np.array([-w * w * s, -(w**3) * c]),
            )
        if self.kind == "scalar_two_sines":
            s2, c2, s4, c4 = math.sin(2 * t), math.cos(2 * t), math.sin(0.4 * t), math.cos(0.4 * t)
            return (
                np.array([0.7 * (s2 + s4)]),
                np.array([0.7 * (2 * c2 + 0.4 * c4)]),
                np.array([0.7 * (-4 * s2 - 0.16 * s4)]),
            )
        z = np.zeros(self.n)
        return z, z, z


@dataclass(frozen=True)
class Setup:
    """One run of a Chapter 2 example: plant, controller, desired trajectory, horizon."""

    name: str
    plant: object
    controller: AdaptiveCompensator
    x0: np.ndarray
    desired: DesiredTrajectory
    horizon: float
    true: TrueParameters
    h: float = 1e-3

    def reference_input(self):
        """``r_d(t)`` by exact inversion of the reference model (§3.6).

        Tabulated once on the half-step grid that RK4 visits (vectorised), computed directly at
        any other time.
        """
        if self.desired.kind == "zero":
            zero = np.zeros(self.controller.m)
            return lambda t: zero
        inversion = ExactInversion(self.controller.design.reference)
        desired = self.desired
        half = 0.5 * self.h
        grid = np.arange(int(round(self.horizon / half)) + 1) * half
        table = inversion(*desired(grid))[1]

        def r_d(t: float) -> np.ndarray:
            k = int(round(t / half))
            if 0 <= k < grid.size and abs(t - grid[k]) <= 1e-9 * half:
                return table[k]
            return inversion(*desired(t))[1]

        return r_d

    def closed_loop(self) -> ClosedLoop:
        return ClosedLoop(self.plant, self.controller, self.reference_input(), self.x0)


# ---------------------------------------------------------------- Example 2.5.1 (Lienard)
#: Limits (u_max, du_max) and horizons of the sub-cases A-F (docs/ch02-saturation.md §4.1).
LIENARD_CASES = {
    "A": dict(limits=(INF, INF), horizon=15.0, variant="V0", task="regulation"),
    "B": dict(limits=(1.0, 2.0), horizon=15.0, variant="V1", task="regulation"),
    "C": dict(limits=(INF, INF), horizon=15.0, variant="V0", task="tracking"),
    "D": dict(limits=(0.6, 2.0), horizon=15.0, variant="V1", task="tracking"),
    "E": dict(limits=(0.53, 2.0), horizon=45.0, variant="V1", task="tracking"),
    "F1": dict(limits=(4.0, 1.0), horizon=15.0, variant="V1", task="tracking", plant="F"),
    "F2": dict(limits=(4.0, 1.0), horizon=15.0, variant="V2", task="tracking", plant="F"),
}

#: PROPOSAL gains of docs/ch02-saturation.md §4.1 (prototype-tested): the dissertation prints none (F16).
LIENARD_GAINS = dict(k_lambda=1.0, Tr=1.0, Gamma=10.0, Ku=10.0)


def lienard_true(plant: Lienard, theta_ref, b_r: float) -> TrueParameters:
    """Ideal parameters of Example 2.5.1 (docs/ch02-saturation.md §4.1)."""
    th_u = np.array([-plant.beta, plant.mu * plant.alpha])
    th_nl = np.array([-plant.gamma, -plant.mu])
    Theta = np.concatenate([np.asarray(theta_ref) - th_u, -th_nl]) / plant.b
    Theta_r = b_r / plant.b
    Theta1 = np.concatenate([Theta, [Theta_r, 0.0, plant.b]])[None, :]
    Theta2 = np.zeros((2, 5))
    Theta2[1] = plant.b * np.concatenate([-Theta, [1.0]])
    return TrueParameters(
        Theta1=Theta1,
        Theta_r=np.array([[Theta_r]]),
        Theta2=Theta2,
        Theta3=np.array([[0.0, plant.b]]),
        BsLambda=np.array([[plant.b]]),
    )


def lienard(
    case: str,
    *,
    theta_ref=(-4.0, -1.6),
    b_r: float = 4.0,
    gains: dict | None = None,
    variant: str | None = None,
    horizon: float | None = None,
    h: float = 1e-3,
) -> Setup:
    """Example 2.5.1, case A-F2.  ``theta_ref = (-4, -1.68)`` reproduces the printed P, K (F14)."""
    spec = LIENARD_CASES[case]
    g = dict(LIENARD_GAINS, **(gains or {}))
    plant = Lienard(mu=-0.1, alpha=0.0) if spec.get("plant") == "F" else Lienard()
    ref = ReferenceModel(
        Ar=np.array([[0.0, 1.0], list(theta_ref)]), Br=np.array([[0.0], [b_r]]), Tr=g["Tr"]
    )
    design = CompensatorDesign(
        reference=ref,
        regressor=lienard_regressor,
        jacobian=lienard_regressor_jacobian,
        s=4,
        Lambda=1.0,
        R1=np.eye(2),
        R2=1.0,
        k_lambda=g["k_lambda"],
        Ku=g["Ku"],
        Gamma1=g.get("Gamma1", g["Gamma"]),
        Gamma_r=g.get("Gamma_r", g["Gamma"]),
        Gamma2=g.get("Gamma2", g["Gamma"]),
        Gamma3=g.get("Gamma3", g["Gamma"]),
    )
    initial = CompensatorInitial(
        xr1=np.zeros(2),
        xr2=np.zeros(1),
        u=np.zeros(1),
        Theta1=np.array([[-1.0, -1.0, 0.0, 1.0, 1.0, 0.0, 4.0]]),
        Theta_r=np.array([[2.0]]),
        Theta2=np.array([[0.0, 0.0, 0.0, 0.0, 0.0], [3.0, 3.0, -1.0, -1.0, 3.0]]),
        Theta3=np.array([[0.0, 4.0]]),
    )
    u_max, du_max = spec["limits"]
    ctrl = AdaptiveCompensator(
        design, initial, CompensatorLimits(u_max, du_max), variant=variant or spec["variant"]
    )
    desired = DesiredTrajectory("zero" if spec["task"] == "regulation" else "lienard_sine", 2)
    return Setup(
        name=f"lienard-{case}",
        plant=plant,
        controller=ctrl,
        x0=np.array([1.0, 1.0]),
        desired=desired,
        horizon=horizon or spec["horizon"],
        true=lienard_true(plant, theta_ref, b_r),
        h=h,
    )


# ---------------------------------------------------------------- Example 2.5.2 (spacecraft)
SPACECRAFT_AR = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-8.0, -12.0, -6.0]])

#: Gains of the reproduction (the dissertation prints none; "Q1 = Q2 = I3" is undefined, F16):
#: every gain I except Gamma1 = 0.1 I.  The spec's PROPOSAL Gamma1 = 10 I regulates the
#: unsaturated case faster (0.007 at 20 s) but drifts to ||x|| ~ 1 when saturated; Gamma1 = 0.1
#: regulates both (0.045 and 0.040 at 20 s).  See tests/missions/test_ch2_open_findings.py.
SPACECRAFT_GAINS = dict(
    k_lambda=1.0, Tr=1.0, Gamma1=0.1, Gamma_r=1.0, Gamma2=1.0, Gamma3=1.0, Ku=1.0
)
#: The spec's proposal (§4.2), kept for the comparison tests.
SPACECRAFT_GAINS_SPEC = dict(SPACECRAFT_GAINS, Gamma1=10.0)


def spacecraft_true(plant: Spacecraft) -> TrueParameters:
    """Ideal parameters of Example 2.5.2 with the sign of (2.4) (flag F12)."""
    Ib = plant.Ib
    Ib_inv = np.linalg.inv(Ib)
    Theta_nl = -Ib_inv @ gyroscopic_matrix(Ib)
    Theta = Ib @ np.hstack([SPACECRAFT_AR, -Theta_nl])
    return TrueParameters(
        Theta1=np.hstack([Theta, Ib, Ib_inv]),
        Theta_r=Ib.copy(),
        Theta2=np.hstack([-SPACECRAFT_AR, Theta_nl, Ib_inv]),
        Theta3=Ib_inv.copy(),
        BsLambda=Ib_inv.copy(),
    )


def spacecraft(
    saturated: bool,
    *,
    gains: dict | None = None,
    variant: str | None = None,
    horizon: float = 20.0,
    h: float = 1e-3,
    initial_overrides: dict | None = None,
) -> Setup:
    """Example 2.5.2: (U) no limits, or (S) u_max = 1, du_max = 0.5 (order as printed, F25)."""
    g = dict(SPACECRAFT_GAINS, **(gains or {}))
    plant = Spacecraft()
    ref = ReferenceModel(Ar=SPACECRAFT_AR, Br=np.eye(3), Tr=g["Tr"])
    design = CompensatorDesign(
        reference=ref,
        regressor=spacecraft_regressor,
        jacobian=spacecraft_regressor_jacobian,
        s=9,
        Lambda=np.eye(3),
        R1=np.eye(3),
        R2=0.1 * np.eye(3),
        k_lambda=g["k_lambda"],
        Ku=g["Ku"],
        Gamma1=g["Gamma1"],
        Gamma_r=g["Gamma_r"],
        Gamma2=g["Gamma2"],
        Gamma3=g["Gamma3"],
    )
    x0 = np.array([0.4, 0.2, -0.2])
    initial = CompensatorInitial(
        xr1=x0.copy(),
        xr2=np.zeros(3),
        u=np.zeros(3),
        Theta1=np.hstack([np.eye(3), np.zeros((3, 6)), np.eye(3), np.zeros((3, 3))]),
        Theta_r=np.eye(3),
        Theta2=np.hstack([-np.eye(3), np.zeros((3, 9))]),
        Theta3=np.zeros((3, 3)),
    )
    if initial_overrides:
        initial = replace(initial, **initial_overrides)
    limits = CompensatorLimits(1.0, 0.5) if saturated else CompensatorLimits()
    ctrl = AdaptiveCompensator(
        design, initial, limits, variant=variant or ("V1" if saturated else "V0")
    )
    return Setup(
        name=f"spacecraft-{'S' if saturated else 'U'}",
        plant=plant,
        controller=ctrl,
        x0=x0,
        desired=DesiredTrajectory("zero", 3),
        horizon=horizon,
        true=spacecraft_true(plant),
        h=h,
    )


# ---------------------------------------------------------------- Example 2.5.3 (scalar)
def scalar_true(plant: ScalarPlant) -> TrueParameters:
    """Ideal parameters of Example 2.5.3 with the sign of (2.4) and th5 = 1/2 (F12, F13)."""
    th = plant.theta
    b = th[5]
    c = np.array([th[0] + 6.0, th[1], th[2], th[3], th[4]])  # f(x) - A_r x = c . F(x)
    Theta = -c / b
    return TrueParameters(
        Theta1=np.concatenate([Theta, [6.0 / b, b]])[None, :],
        Theta_r=np.array([[6.0 / b]]),
        Theta2=np.concatenate([c, [b]])[None, :],
        Theta3=np.array([[b]]),
        BsLambda=np.array([[b]]),
    )


def scalar(
    du_max: float, *, u_max: float = 0.94, k_lambda: float = 1.0, Tr: float = 0.1, h: float = 1e-3
) -> Setup:
    """Example 2.5.3 with u_max = 0.94 and the given rate bound (inf: Fig. 2.11, 3: Fig. 2.12)."""
    plant = ScalarPlant()
    ref = ReferenceModel(Ar=np.array([[-6.0]]), Br=np.array([[6.0]]), Tr=Tr)
    gamma = 15.5
    design = CompensatorDesign(
        reference=ref,
        regressor=scalar_regressor,
        jacobian=scalar_regressor_jacobian,
        s=5,
        Lambda=1.0,
        R1=5.0,
        R2=0.1,
        k_lambda=k_lambda,
        Ku=400.0,
        Gamma1=gamma,
        Gamma_r=gamma,
        Gamma2=gamma,
        Gamma3=gamma,
    )
    initial = CompensatorInitial(
        xr1=np.zeros(1),
        xr2=np.zeros(1),
        u=np.zeros(1),
        Theta1=np.zeros((1, 7)),
        Theta_r=np.array([[5.0]]),
        Theta2=np.zeros((1, 6)),
        Theta3=np.zeros((1, 1)),
    )
    ctrl = AdaptiveCompensator(design, initial, CompensatorLimits(u_max, du_max), variant="V1")
    return Setup(
        name=f"scalar-{'rate' if np.isfinite(du_max) else 'amplitude'}",
        plant=plant,
        controller=ctrl,
        x0=np.zeros(1),
        desired=DesiredTrajectory("scalar_two_sines", 1),
        horizon=50.0,
        true=scalar_true(plant),
        h=h,
    )
