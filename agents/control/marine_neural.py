"""Chapter 4: neural-network-based MRAC, Theorems 4.3.1 (model known) and 4.3.2 (adaptive).

Implemented for the fully actuated vessel of Remark 4.3.5, example (4.36):
``e1 = x_r1 - eta``, ``Q1 = J(psi)``, ``q2 = J^T(psi) x_r2 - nu`` (so ``dq2/dnu = -I3`` is
constant, as Theorem 4.3.2 requires), ``V_s = |e1|^2 / 2``, ``alpha = 1``, ``G1 = g1 I3``,
``G2 = g2 I3``.  Then (4.14) ``q2_des = -g1 J^T e1`` and, with ``de1/dt = J q2``,
``dq2_des/dt = -g1 (r S3 J^T e1 + q2)``, ``S3 = [[0, 1, 0], [-1, 0, 0], [0, 0, 0]]``.

(4.12) ``w = r S3 J^T x_r2 + J^T dx_r2/dt - dq2_des/dt + e2 + G2^{-1} J^T e1``;
(4.24) ``tau = -Lambda(Theta w + W sigma(x))``; (4.25)-(4.26)
``dTheta/dt = G2 e2 w^T Gamma1 - sigma1 Theta``, ``dW/dt = G2 e2 sigma^T Gamma2 - sigma2 W``.

``Lambda = -I3`` (Remark 4.3.5: a sign flip is needed for ``Theta* = (dq2/dnu B_bar Lambda)^{-1}``
to be positive definite); then ``Theta* = M`` and, with the **basis** ``sigma = phi1(nu)`` of
(5.6) (DECIDE-3: exact for this hull, so ``sigma1 = sigma2 = 0`` is allowed, Remark 4.3.4),
``W* = L`` of (5.5).  The basis is pluggable: any ``sigma(nu) -> R^q`` (e.g. a single hidden
layer of fixed random features) may be passed with its ``q``; the theorem then gives uniform
ultimate boundedness with sigma-modification.  Theorem 4.3.1 is this law with
``Theta = Theta*``, ``W = W*`` held (``adapt=False``): (4.21)-(4.22) hold exactly.

Closed-loop state: ``[eta (3), nu (3), x_r1 (3), x_r2 (3), Theta (9), W (3 q)]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from refswarm.dynamics.integrate import Trajectory, simulate
from refswarm.dynamics.marine import FullyActuatedVehicle, phi1

S3 = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def _jt(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class NeuralGains:
    """g1, g2, reference (4.7) (scalar omega0, zeta), adaptation and leakage gains."""

    g1: float = 1.0
    g2: float = 1.0
    omega0: float = 0.5
    zeta: float = 1.0
    gamma1: float = 1.0
    gamma2: float = 1.0
    sigma1: float = 0.0
    sigma2: float = 0.0


class NeuralMRAC:
    """Theorem 4.3.2 (``adapt=True``) or 4.3.1 (``adapt=False``) for example (4.36)."""

    def __init__(
        self,
        gains: NeuralGains,
        theta0: np.ndarray,
        w0: np.ndarray,
        basis: Callable[[np.ndarray], np.ndarray] = phi1,
        adapt: bool = True,
    ) -> None:
        self.g = gains
        self.theta0 = np.asarray(theta0, float).reshape(3, 3)
        self.w0 = np.asarray(w0, float)
        self.q = self.w0.shape[1]
        self.basis = basis
        self.adapt = adapt

    def evaluate(self, x: np.ndarray, xr: np.ndarray, rs: np.ndarray, xc: np.ndarray):
        """``(tau, dxc, e1, e2)`` at one instant; ``rs`` is the reference input (4.7)."""
        g = self.g
        eta, nu = x[0:3], x[3:6]
        xr1, xr2 = xr[0:3], xr[3:6]
        th = xc[0:9].reshape(3, 3)
        wm = xc[9:].reshape(3, self.q)
        jt = _jt(float(eta[2]))
        r = float(nu[2])
        e1 = xr1 - eta
        q2 = jt @ xr2 - nu
        q2des = -g.g1 * (jt @ e1)
        e2 = q2 - q2des
        dxr2 = -(g.omega0**2) * xr1 - 2 * g.zeta * g.omega0 * xr2 + g.omega0**2 * rs
        dq2des = -g.g1 * (r * (S3 @ (jt @ e1)) + q2)
        w = r * (S3 @ (jt @ xr2)) + jt @ dxr2 - dq2des + e2 + (jt @ e1) / g.g2
        sig = self.basis(nu)
        tau = th @ w + wm @ sig  # Lambda = -I3
        if self.adapt:
            dth = g.g2 * g.gamma1 * np.outer(e2, w) - g.sigma1 * th
            dw = g.g2 * g.gamma2 * np.outer(e2, sig) - g.sigma2 * wm
            dxc = np.concatenate([dth.ravel(), dw.ravel()])
        else:
            dxc = np.zeros_like(xc)
        return tau, dxc, e1, e2


def run_neural(
    vehicle: FullyActuatedVehicle,
    ctl: NeuralMRAC,
    desired: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]],
    x0: np.ndarray,
    xr0: np.ndarray,
    t_final: float,
    h: float,
    every: int = 10,
) -> Trajectory:
    """Integrate plant + reference + law; ``desired(t) -> (x_d, dx_d, ddx_d)`` in R^3 each,
    with the reference input (6.53) ``r_s = omega0^{-2}(ddx_d + 2 zeta omega0 dx_d) + x_d``."""
    g = ctl.g

    def rs_of(t: float) -> np.ndarray:
        xd, dxd, ddxd = desired(t)
        return (ddxd + 2 * g.zeta * g.omega0 * dxd) / g.omega0**2 + xd

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        x, xr, xc = z[0:6], z[6:12], z[12:]
        rs = rs_of(t)
        tau, dxc, _, _ = ctl.evaluate(x, xr, rs, xc)
        dxr = np.concatenate(
            [
                xr[3:6],
                -(g.omega0**2) * xr[0:3] - 2 * g.zeta * g.omega0 * xr[3:6] + g.omega0**2 * rs,
            ]
        )
        return np.concatenate([vehicle.derivative(x, tau), dxr, dxc])

    def observe(t: float, z: np.ndarray) -> dict:
        tau, _, e1, e2 = ctl.evaluate(z[0:6], z[6:12], rs_of(t), z[12:])
        return {"tau": tau, "e1": e1, "e2": e2}

    z0 = np.concatenate(
        [np.asarray(x0, float), np.asarray(xr0, float), ctl.theta0.ravel(), ctl.w0.ravel()]
    )
    return simulate(rhs, z0, t_final, h, observe=observe, every=every, stop_on_divergence=True)
