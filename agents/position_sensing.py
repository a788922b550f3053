"""Position-only sensing for a double-integrator vehicle: Chapter 7 velocity observer.

A vehicle that measures only its position ``y = p`` (quantised, noisy, sampled once per
reference tick) reconstructs its velocity with the prediction-based observer of Theorem 7.3.1.
For ``dp/dt = v`` the measured dynamics are ``f1(y, x2) = x2`` (``m = p = dim``), so
``W1 = 0``, ``W2 = I`` and the observer needs neither the mass, the drag nor the input (Chapter
7 uses only ``f1``).  The AIVSDE of (7.29)-(7.31) supplies ``z ~ dy/dt`` and ``dz``.

The default gains are chosen for RK4 at the missions' 10 ms tick: every eigenvalue of the
observer + estimator stays below about 40 rad/s (``h lambda < 0.4``).
"""

from __future__ import annotations

import numpy as np

from refswarm.agents.control.observers.aivsde import AivsdeGains
from refswarm.agents.control.observers.prediction_observer import (
    MeasuredModel,
    ObserverDesign,
    PredictionObserver,
)
from refswarm.dynamics.measurement import SmoothingFilter, quantise

SENSING_DEFAULTS = dict(
    position_only=0,  # 1: the controller sees quantised noisy positions + observed velocity
    position_quantum=0.005,  # m
    position_noise_std=0.005,  # m (Gaussian, drawn once per tick)
    position_filter_wn=0.0,  # rad/s of the Section 7.5 smoothing filter (0: no filter)
    sensing_seed=0,
    obs_a1=-4.0,
    obs_a2=-10.0,
    obs_q1=3.0,
    obs_q2=4.0,
)


def velocity_observer(dim: int, o: dict) -> PredictionObserver:
    """Theorem 7.3.1 observer for ``dp/dt = v`` with the gains in ``o`` (SENSING_DEFAULTS)."""
    eye, zero = np.eye(dim), np.zeros((dim, dim))
    model = MeasuredModel(
        m=dim, p=dim, f1=lambda y, v, t: v, W1=lambda y, v, t: zero, W2s=lambda y, v, t: eye
    )
    design = ObserverDesign(
        A1=o["obs_a1"] * eye, A2=o["obs_a2"] * eye, Q1=o["obs_q1"] * eye, Q2=o["obs_q2"] * eye,
        K=zero,
    )  # fmt: skip
    est = AivsdeGains(k1=5.0, k2=5.0, kb=2.0, alpha_r=0.0, mu=0.1, kr0=0.5, tau_f=0.05)
    return PredictionObserver(model, design, est)


class PositionSensor:
    """Measurement ``y = quantise(p + noise)`` held over a tick, optionally smoothed."""

    def __init__(self, dim: int, o: dict, p0: np.ndarray) -> None:
        self.q = float(o["position_quantum"])
        self.std = float(o["position_noise_std"])
        seed = int(o["sensing_seed"]) + int(round(1000 * float(np.sum(np.abs(p0)))))
        self.rng = np.random.default_rng(seed)
        wn = float(o["position_filter_wn"])
        self.filter = SmoothingFilter(dim, wn=wn) if wn > 0 else None

    def measure(self, p: np.ndarray) -> np.ndarray:
        y = p + (self.rng.normal(0.0, self.std, p.shape) if self.std > 0 else 0.0)
        return quantise(y, self.q) if self.q > 0 else y
