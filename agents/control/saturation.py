"""Theorem 2.4.1: actuator amplitude and rate saturation through the reference input.

The compensator of Theorem 2.3.1 makes the control rate affine in the reference input,
``du/dt = H(S, r) = c(S) + M(S) r`` (2.67).  Given the desired reference input ``r_d``, the
candidate rate ``w = H(S, r_d)`` is limited component-wise by the diagonal matrix
``Sigma(u, w)`` of (2.70)-(2.72), and the reference input is recomputed by the exact inverse
``r = H^{-1}(S, Sigma w)`` (2.73), so that ``du/dt = Sigma w`` (2.74) while the adaptive laws
stay unchanged.  Amplitude and rate bounds then hold by construction.

The functions here are pure and work for any affine map (they are reused by the quadrotor and
marine controllers).
"""

from __future__ import annotations

import numpy as np


def sigma_star(u: np.ndarray, w: np.ndarray, u_max: float, du_max: float) -> np.ndarray:
    """Component-wise limiting factors sigma*(u_i, w_i) of (2.70)-(2.71).

    Parameters
    ----------
    u : ndarray
        Current control (actuator state), shape (m,).
    w : ndarray
        Candidate control rate ``du*/dt``, shape (m,).
    u_max, du_max : float
        Amplitude and rate bounds (``numpy.inf`` for none).

    Returns
    -------
    ndarray
        Factors in [0, 1]: 0 on the amplitude boundary pushing outward (|u_i| >= u_max and
        u_i w_i > 0, the boundary test of docs/ch02-saturation.md §3.4), ``du_max/|w_i|`` when the rate bound is
        exceeded, 1 otherwise; sigma* = sigma at w_i = 0 (flag F35).
    """
    if u.shape == (1,):  # scalar fast path, same rules
        u0, w0 = float(u[0]), float(w[0])
        s0 = 0.0 if (abs(u0) >= u_max and u0 * w0 > 0.0) else 1.0
        if abs(w0) > du_max:
            s0 = min(s0, du_max / abs(w0))
        return np.array([s0])
    sig = np.where((np.abs(u) >= u_max) & (u * w > 0.0), 0.0, 1.0)
    if du_max < np.inf:
        aw = np.abs(w)
        over = aw > du_max
        if over.any():
            sig = np.minimum(sig, np.where(over, du_max / np.where(over, aw, 1.0), 1.0))
    return sig


def limit_rate(u: np.ndarray, w: np.ndarray, u_max: float, du_max: float) -> np.ndarray:
    """The applied rate ``Sigma(u, w) w`` of (2.72)-(2.74)."""
    return sigma_star(u, w, u_max, du_max) * w


def reshape_reference(
    r_d: np.ndarray, w: np.ndarray, w_sat: np.ndarray, M_inv: np.ndarray | float
) -> np.ndarray:
    """Reference input that makes the affine compensator produce ``w_sat`` (2.73).

    With ``H(S, r) = c + M r`` and ``w = H(S, r_d)``, the exact inverse
    ``H^{-1}(S, w_sat) = r_d + M^{-1} (w_sat - w)`` is returned; it equals ``r_d`` to the bit
    where no component is limited.
    """
    dw = w_sat - w
    if not np.any(dw):
        return np.array(r_d, dtype=float, copy=True)
    if np.ndim(M_inv) == 0:
        return r_d + M_inv * dw
    return r_d + M_inv @ dw


def rk4_overshoot_bound(h: float, du_max: float) -> float:
    """How far one RK4 step of ``du/dt = Sigma w`` (2.74) can carry ``u`` beyond ``u_max``.

    Sigma* is evaluated at every stage, so each stage rate ``k_i`` obeys ``|k_i| <= du_max``
    and is ``<= 0`` (pushing outward: 0) at a stage that lies on or beyond the bound, while the
    step starts inside (after the previous clamp).  Maximising
    ``u0 + h (k1 + 2 k2 + 2 k3 + k4) / 6 - u_max`` over these linear constraints, for every
    pattern of stages inside/outside, gives ``h du_max / 2`` (attained: u0 = u_max, k1 = 0,
    stage 2 inside at full rate, stage 3 beyond, stage 4 inside at full rate).  The
    post-step clamp removes exactly this discretisation overshoot; a larger move means the
    limits were not imposed by the compensator.  With no rate bound the overshoot is not
    bounded by the limits (``inf``).
    """
    return 0.5 * h * du_max


def clip_amplitude(u: np.ndarray, u_max: float) -> np.ndarray:
    """Post-step projection onto |u_i| <= u_max.

    RK4 stage mixing can overshoot the bound by up to :func:`rk4_overshoot_bound`; the
    projection removes that discretisation error only (callers observe the command before it).
    """
    if not np.isfinite(u_max):
        return u
    return np.clip(u, -u_max, u_max)
