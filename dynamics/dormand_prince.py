"""The Dormand-Prince 5(4) pair with SciPy's error control, for compiled closed loops.

The tableau, the error estimate (fifth-order solution, embedded fourth-order error with the
FSAL stage), the RMS error norm scaled by ``atol + rtol max(|y|, |y_new|)``, the step-size
rule (safety 0.9, factor in [0.2, 10], no growth right after a rejection) and the initial
step are those of ``scipy.integrate.solve_ivp(method="RK45")`` (Hairer, Norsett and Wanner,
*Solving ODEs I*, §II.4), so a compiled loop that uses them takes SciPy's steps on the same
right-hand side: the same accuracy, without the interpreter's cost per stage.

The loop itself lives next to its right-hand side (a compiled kernel cannot take an
arbitrary Python function): see ``refswarm.agents.closed_loop_kernel.spacecraft_adaptive``.
"""

from __future__ import annotations

import math

import numpy as np

from refswarm.dynamics.compiled import kernel

#: Nodes, stage matrix, fifth-order weights and error weights (7 stages with FSAL).
C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
A = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [1 / 5, 0.0, 0.0, 0.0, 0.0],
        [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
        [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    ]
)
B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
#: Order of the error estimator (the exponent of the step rule is ``-1 / (ORDER + 1)``).
ORDER = 4
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0


@kernel
def rms_scaled(v, y, y_new, rtol, atol):  # pragma: no cover - compiled
    """``sqrt(mean((v / (atol + rtol max(|y|, |y_new|)))^2))``."""
    acc = 0.0
    n = v.shape[0]
    for i in range(n):
        s = atol + rtol * max(abs(y[i]), abs(y_new[i]))
        q = v[i] / s
        acc += q * q
    return math.sqrt(acc / n)


@kernel
def step_factor(err_norm, rejected_before):  # pragma: no cover - compiled
    """The factor applied to the step after an error norm ``err_norm``."""
    if err_norm < 1.0:
        if err_norm == 0.0:
            f = MAX_FACTOR
        else:
            f = min(MAX_FACTOR, SAFETY * err_norm ** (-1.0 / (ORDER + 1)))
        if rejected_before:
            f = min(1.0, f)
        return f
    return max(MIN_FACTOR, SAFETY * err_norm ** (-1.0 / (ORDER + 1)))


@kernel
def initial_step(y0, f0, f1, h0, rtol, atol):  # pragma: no cover - compiled
    """SciPy's second estimate of the first step, given ``f1 = f(t0 + h0, y0 + h0 f0)``."""
    d1 = rms_scaled(f0, y0, y0, rtol, atol)
    n = y0.shape[0]
    diff = np.empty(n)
    for i in range(n):
        diff[i] = f1[i] - f0[i]
    d2 = rms_scaled(diff, y0, y0, rtol, atol) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (ORDER + 1))
    return min(100.0 * h0, h1)


@kernel
def first_guess(y0, f0, rtol, atol):  # pragma: no cover - compiled
    """SciPy's first estimate ``h0`` of the first step."""
    d0 = rms_scaled(y0, y0, y0, rtol, atol)
    d1 = rms_scaled(f0, y0, y0, rtol, atol)
    if d0 < 1e-5 or d1 < 1e-5:
        return 1e-6
    return 0.01 * d0 / d1


__all__ = ["A", "B", "C", "E", "ORDER", "first_guess", "initial_step", "rms_scaled", "step_factor"]
