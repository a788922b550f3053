"""Theorem 7.3.1 for a double integrator ``dp/dt = v`` (position-only vehicles), compiled.

For ``f1(y, x2) = x2`` with ``m = p = dim`` the Jacobians of (7.10) are ``W1 = 0``, ``W2 = I``,
``W3 = 0`` and the completion ``W_a`` is empty, so law (7.13) needs no linear solve:
``dxhat2 = P2^-1 P1 e1 - A1 ((A1 + P1^-1 K) e1 - e2) + dz + A2 e2``, ``dxhat1 = x2 - P1^-1 K e1``
(7.8), ``domega = 0``, ``dOmega = omega``; the AIVSDE (7.29)-(7.31) (form "tilde", switch "sat",
adaptation "ode", the Z-filter of D-3) runs on ``r = y + Omega``.  State layout as in
:class:`refswarm.agents.control.observers.prediction_observer.PredictionObserver`:
``[xhat1, xhat2, omega, Omega, gamma, int(r - gamma), k_r, z]`` (``dim`` each).

:func:`observer_rates` is the kernel; :func:`pack_observer` takes the constants from a
``PredictionObserver`` built for this model (``refswarm.agents.position_sensing``), which stays
the general implementation (and the oracle of this specialisation in the tests).
"""

from __future__ import annotations

import numpy as np

from refswarm.dynamics.compiled import kernel

#: number of scalar gains after the five dim x dim matrices of :func:`pack_observer`
_N_GAINS = 6


def pack_observer(obs) -> np.ndarray:
    """``[A1, A2, D, P2^-1 P1, A1 + D (row-major), k1, k2, kb, alpha_r, mu, tau_f]``."""
    g = obs.est.g
    if (g.form, g.switch, g.adaptation) != ("tilde", "sat", "ode"):
        raise ValueError("the compiled observer supports the AIVSDE form tilde/sat/ode only")
    d = obs.d
    mats = [d.A1, d.A2, d.D, obs._P2inv_P1, obs._A1D]
    gains = [g.k1, g.k2, g.kb, g.alpha_r, g.mu, g.tau_f]
    return np.ascontiguousarray(np.concatenate([np.ravel(a) for a in mats] + [gains]), float)


@kernel
def _mv(c, off, m, v, out):  # pragma: no cover - compiled
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += c[off + i * m + j] * v[j]
        out[i] = acc


@kernel
def observer_rates(s, y, c, ds):  # pragma: no cover - compiled
    """``ds`` of the observer state ``s`` for the measurement ``y`` (see the module docstring)."""
    m = y.shape[0]
    mm = m * m
    g = 5 * mm
    k1, k2, kb, alpha_r, mu, tau_f = c[g], c[g + 1], c[g + 2], c[g + 3], c[g + 4], c[g + 5]
    e1 = np.empty(m)
    z = np.empty(m)
    dz = np.empty(m)
    for i in range(m):
        r = y[i] + s[3 * m + i]
        gam = s[4 * m + i]
        err = r - gam
        sigma = k2 * err + k1 * s[5 * m + i]
        sw = min(max(sigma / mu, -1.0), 1.0)
        dkr = alpha_r if abs(sigma) >= mu else 0.0
        dgam = (s[6 * m + i] * sw + kb * sigma) + (k1 / k2) * err
        z[i] = s[7 * m + i]
        dz[i] = (dgam - z[i]) / tau_f
        ds[4 * m + i] = dgam
        ds[5 * m + i] = err
        ds[6 * m + i] = dkr
        ds[7 * m + i] = dz[i]
        e1[i] = y[i] - s[i]
    A1e1 = np.empty(m)
    _mv(c, 0, m, e1, A1e1)
    e2 = np.empty(m)
    for i in range(m):
        e2[i] = ((s[m + i] + s[2 * m + i]) + A1e1[i]) - z[i]
    t = np.empty(m)
    _mv(c, 4 * mm, m, e1, t)  # (A1 + D) e1
    for i in range(m):
        t[i] = t[i] - e2[i]
    a1t = np.empty(m)
    _mv(c, 0, m, t, a1t)
    pe = np.empty(m)
    _mv(c, 3 * mm, m, e1, pe)
    a2e2 = np.empty(m)
    _mv(c, mm, m, e2, a2e2)
    de = np.empty(m)
    _mv(c, 2 * mm, m, e1, de)
    for i in range(m):
        ds[m + i] = ((pe[i] - a1t[i]) + dz[i]) + a2e2[i]
        ds[i] = s[m + i] - de[i]
        ds[2 * m + i] = 0.0
        ds[3 * m + i] = s[2 * m + i]


__all__ = ["observer_rates", "pack_observer"]
