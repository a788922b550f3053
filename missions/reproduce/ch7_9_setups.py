"""Closed loops of Examples 7.4.1-7.4.3, 8.5.1-8.5.3 and 9.5.1-9.5.3 (spec ch07-09, profile R1).

Every setup is one flat ODE ``[plant x, controller/observer s]`` integrated by fixed-step RK4
(:func:`refswarm.dynamics.integrate.simulate`).  ``evaluate(t, s, x) -> (ds, u, signals)`` sees the true
state only through the measurement ``y`` (and, in Ex. 7.4.3, through the test input tau of D-7,
which the observer does not use).  ``eps`` is the measured derivative-estimator error of spec
1.4.8, computed from the true ``dy`` (known in simulation only).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from refswarm.agents.control.observers.aivsde import AivsdeGains
from refswarm.agents.control.observers.output_feedback import (
    ControlledModel,
    ObserverBasedController,
    TrackingDesign,
)
from refswarm.agents.control.observers.output_predictor import (
    PredictorController,
    PredictorDesign,
    corollary_predictor,
)
from refswarm.agents.control.observers.prediction_observer import (
    MeasuredModel,
    ObserverDesign,
    PredictionObserver,
)
from refswarm.dynamics import helicopter3dof as heli
from refswarm.dynamics.integrate import simulate
from refswarm.dynamics.measurement import Sampler, SmoothingFilter, quantise
from refswarm.dynamics.nonaffine_examples import Oscillator, ThreeState, ThreeStateInput, sech2

DEG = math.pi / 180.0


@dataclass
class Setup:
    """One closed loop: plant ``rhs(t, x, u)``, ``evaluate(t, s, x)``, initial states, step."""

    plant: Callable[[float, np.ndarray, np.ndarray], np.ndarray]
    evaluate: Callable
    x0: np.ndarray
    s0: np.ndarray
    h: float
    horizon: float
    ctrl: object
    eps: Callable[[float, np.ndarray, np.ndarray, dict], np.ndarray]
    info: dict = field(default_factory=dict)

    def rhs(self, t: float, X: np.ndarray) -> np.ndarray:
        n = self.x0.size
        ds, u, _ = self.evaluate(t, X[n:], X[:n])
        return np.concatenate([self.plant(t, X[:n], u), ds])


@dataclass
class Result:
    t: np.ndarray
    x: np.ndarray
    s: np.ndarray
    log: dict[str, np.ndarray]
    setup: Setup
    diverged: float | None = None


def run(setup: Setup, horizon: float | None = None, sample: float = 0.01) -> Result:
    """Integrate ``setup`` and log ``u``, ``eps`` and the controller signals every ``sample``."""
    horizon = setup.horizon if horizon is None else horizon
    n = setup.x0.size
    keys = ("xhat1", "xhat2", "v", "z", "e1", "e2", "e1o", "e2o", "e1t", "e2t", "omega", "yd")

    def observe(t, X):
        ds, u, sig = setup.evaluate(t, X[n:], X[:n])
        out = {"u": u, "eps": setup.eps(t, X[:n], u, sig)}
        for k in keys:
            if k in sig:
                out[k] = np.asarray(sig[k], dtype=float)
        for k in ("V", "Vo"):
            if k in sig:
                out[k] = np.array([sig[k]])
        return out

    every = max(1, int(round(sample / setup.h)))
    tr = simulate(
        setup.rhs,
        np.concatenate([setup.x0, setup.s0]),
        horizon,
        setup.h,
        observe=observe,
        every=every,
        stop_on_divergence=True,
    )
    div = None if tr.diverged is None else tr.diverged.t
    log = {k: np.vstack(v) if np.ndim(v) > 1 else np.asarray(v) for k, v in tr.outputs.items()}
    return Result(tr.t, tr.x[:, :n], tr.x[:, n:], log, setup, div)


def _obs_eval(obs: PredictionObserver, meas: Callable | None = None, tau=None):
    """Adapter: a Chapter 7 observer fed with ``y = x[:m]`` (or a measurement chain)."""
    m = obs.m

    def evaluate(t, s, x):
        y = x[:m]
        ds, sig = obs.evaluate(t, s, y)
        u = np.zeros(0) if tau is None else tau(t, x)
        return ds, u, sig

    return evaluate


# --------------------------------------------------------------------------------------------
# Chapter 7
# --------------------------------------------------------------------------------------------

EST_7_4_1 = AivsdeGains(k1=10.0, k2=20.0, kb=10.0, alpha_r=0.0, mu=1.0, kr0=145.0)


def oscillator_model(osc: Oscillator) -> MeasuredModel:
    """``f1`` of (7.32) and ``w1``, ``w2`` of (7.36) as the observer's model (m = p = 1)."""
    return MeasuredModel(
        m=1,
        p=1,
        f1=lambda y, x2, t: np.array([osc.f1(y[0], x2[0])]),
        W1=lambda y, x2, t: np.array([[osc.w1(y[0], x2[0])]]),
        W2s=lambda y, x2, t: np.array([[osc.w2(y[0], x2[0])]]),
    )


def design_7_4_1() -> ObserverDesign:
    return ObserverDesign(A1=-10.0, A2=-100.0, Q1=10.0, Q2=80.0, K=0.0)


def ch7_ex1(est: AivsdeGains = EST_7_4_1, h: float = 1e-4) -> Setup:
    """Example 7.4.1: x0 = (2, 2), xhat0 = (1, 0), gamma0 = 2, z(0) = 0."""
    osc = Oscillator()
    obs = PredictionObserver(oscillator_model(osc), design_7_4_1(), est)
    x0 = np.array([2.0, 2.0])
    s0 = obs.initial_state(x0[:1], [1.0], [0.0])

    def eps(t, x, u, sig):  # eps = dy + omega - z (omega = 0, m = p)
        return np.array([osc.f1(x[0], x[1])]) - sig["z"]

    return Setup(lambda t, x, u: osc.rhs(x), _obs_eval(obs), x0, s0, h, 15.0, obs, eps)


def three_state_model() -> MeasuredModel:
    """(7.43)-(7.45): ``W1(y)``, ``W2s = 3 [cos, sin]^T``, ``W_a = 3 [-sin, cos]^T``."""

    def W1(y, x2, t):
        return np.array([[-3.0 * y[0] ** 2, sech2(y[1])], [4.0 * sech2(y[0]), -2.0 * sech2(y[1])]])

    return MeasuredModel(
        m=2,
        p=1,
        f1=lambda y, x2, t: ThreeState.f1(y, x2[0]),
        W1=W1,
        W2s=lambda y, x2, t: 3.0 * np.array([[np.cos(x2[0])], [np.sin(x2[0])]]),
        Wa=lambda y, x2, t: 3.0 * np.array([[-np.sin(x2[0])], [np.cos(x2[0])]]),
    )


def design_7_4_2() -> ObserverDesign:
    return ObserverDesign(
        A1=-10.0 * np.eye(2), A2=-30.0 * np.eye(2), Q1=10.0 * np.eye(2), Q2=8.0 * np.eye(2),
        K=-150.0 * np.eye(2),
    )  # fmt: skip


def ch7_ex2(exponent: int = 3, printed_sign: bool = False, h: float = 1e-4) -> Setup:
    """Example 7.4.2 (corrected: exponent 3 (A-17), "+" sign (A-18)); the printed forms as options."""
    plant = ThreeState(exponent=exponent)
    obs = PredictionObserver(three_state_model(), design_7_4_2(), EST_7_4_1, printed_sign)
    x0 = np.array([2.0, 2.0, -1.0])
    s0 = obs.initial_state(x0[:2], [0.0, 0.0], [0.0])

    def eps(t, x, u, sig):
        return ThreeState.f1(x[:2], x[2]) + sig_omega(sig) - sig["z"]

    setup = Setup(lambda t, x, u: plant.rhs(x), _obs_eval(obs), x0, s0, h, 10.0, obs, eps)
    setup.info = {"exponent": exponent, "printed_sign_A18": printed_sign}
    return setup


def sig_omega(sig: dict) -> np.ndarray:
    return sig.get("omega", 0.0)


# Helicopter -----------------------------------------------------------------------------------

PHI_R = 3.3 * DEG
THETA_R = -22.0 * DEG


def heli_reference(t: float):
    """``y_d = [3.3 sin(t/8), -22 cos(t/4)]`` deg (Ex. 8.5.3, 9.5.3) with two derivatives."""
    yd = np.array([PHI_R * math.sin(t / 8), THETA_R * math.cos(t / 4)])
    dyd = np.array([PHI_R * math.cos(t / 8) / 8, -THETA_R * math.sin(t / 4) / 4])
    ddyd = np.array([-PHI_R * math.sin(t / 8) / 64, -THETA_R * math.cos(t / 4) / 16])
    return yd, dyd, ddyd


def pd_input(plant: heli.Helicopter, kp: float = 4.0, kd: float = 4.0):
    """D-7: the true-state PD with model compensation used as the unspecified input of Ex. 7.4.3."""

    def tau(t, x):
        yd = heli_reference(t)[0]
        c = plant.Theta1 @ heli.varphi(x[:3])
        return np.array(
            [
                (-c[0] + kp * (yd[0] - x[0]) - kd * x[3]) / plant.Theta2[0, 0],
                (-c[1] + kp * (yd[1] - x[1]) - kd * x[4]) / plant.Theta2[1, 1],
            ]
        )

    return tau


def heli_model() -> MeasuredModel:
    """``f1 = J(eta) nuhat``, ``W1`` of spec 2.6, ``W2s = J(eta)`` (m = p = 3)."""
    return MeasuredModel(
        m=3,
        p=3,
        f1=lambda y, nu, t: heli.J(y) @ nu,
        W1=lambda y, nu, t: heli.W1(y, nu),
        W2s=lambda y, nu, t: heli.J(y),
    )


EST_7_4_3 = AivsdeGains(k1=10.0, k2=15.0, kb=0.5, alpha_r=0.0, mu=1.0, kr0=1.0)


def design_7_4_3(root: str = "max") -> ObserverDesign:
    return ObserverDesign(
        A1=-4.0 * np.eye(3), A2=-40.0 * np.eye(3), Q1=12.0 * np.eye(3), Q2=40.0 * np.eye(3),
        K=np.zeros((3, 3)), root=root,
    )  # fmt: skip


def ch7_ex3(
    theta32: float = -0.02,
    quantised: bool = False,
    smoothing: bool = True,
    h: float = 1e-3,
    root: str = "max",
    sample_period: float | None = None,
    noise_std: float = 0.0,
    seed: int = 0,
) -> Setup:
    """Example 7.4.3 (and Fig. 7.8 when ``quantised``): eta0 = (5, -27, 10) deg, nu0 = 0,
    etahat0 = eta0 + 1 deg, nuhat0 = 5 deg/s (A-20), PD test input (D-7).

    With quantisation the observer sees the encoder output ``pi/2048 round(eta / (pi/2048))``,
    smoothed (if ``smoothing``) by the Section 7.5 filter, wherever it uses the measurement (D-8).
    ``sample_period`` adds a zero-order hold of the encoder output with seeded Gaussian noise of
    ``noise_std`` rad added before quantisation.
    """
    plant = heli.Helicopter(Theta1=heli.theta1(theta32))
    obs = PredictionObserver(heli_model(), design_7_4_3(root), EST_7_4_3)
    tau = pd_input(plant)
    eta0 = np.array([5.0, -27.0, 10.0]) * DEG
    x0 = np.concatenate([eta0, np.zeros(3)])
    y0 = quantise(eta0) if quantised else eta0
    s_obs = obs.initial_state(y0, eta0 + DEG, np.full(3, 5.0 * DEG))
    filt = SmoothingFilter(3) if (quantised and smoothing) else None
    nf = 0 if filt is None else filt.size
    s0 = s_obs if filt is None else np.concatenate([filt.initial_state(y0), s_obs])

    sampler = None if sample_period is None else Sampler(sample_period, noise_std, seed)

    def evaluate(t, s, x):
        y = x[:3] if sampler is None else sampler(t, x[:3])
        y = quantise(y) if quantised else y
        if filt is not None:
            dsf = filt.derivative(s[:nf], y)
            y = s[:3]
        ds, sig = obs.evaluate(t, s[nf:], y)
        if filt is not None:
            ds = np.concatenate([dsf, ds])
            sig["y_used"] = y
        sig["xhat1"] = s[nf : nf + 3]
        return ds, tau(t, x), sig

    def eps(t, x, u, sig):
        return heli.J(x[:3]) @ x[3:] - sig["z"]

    setup = Setup(lambda t, x, u: plant.rhs(x, u), evaluate, x0, s0, h, 30.0, obs, eps)
    setup.info = {
        "theta1_32": theta32, "quantised": quantised, "smoothing": smoothing, "nf": nf,
        "sample_period": sample_period, "noise_std": noise_std,
    }  # fmt: skip
    return setup


# --------------------------------------------------------------------------------------------
# Chapter 8
# --------------------------------------------------------------------------------------------

EST_8_5_1 = AivsdeGains(k1=10.0, k2=20.0, kb=30.0, alpha_r=0.1, mu=0.2, kr0=10.0)


def scalar_reference(t: float):
    """``y_d = -5 cos t`` (Ex. 8.5.1, 9.5.1)."""
    return (np.array([-5 * math.cos(t)]), np.array([5 * math.sin(t)]), np.array([5 * math.cos(t)]))


def vector_reference(t: float):
    """``y_d = [2 sin 2t, 1 + sin(2t)/2]`` (Ex. 8.5.2, 9.5.2)."""
    s, c = math.sin(2 * t), math.cos(2 * t)
    return (np.array([2 * s, 1 + 0.5 * s]), np.array([4 * c, c]), np.array([-8 * s, -2 * s]))


def ch8_ex1(u_max: float | None = 5.0, h: float = 1e-4, est: AivsdeGains = EST_8_5_1) -> Setup:
    """Example 8.5.1: q = 0, B = 1, alpha2 = alpha3 = 1, u clipped to +-u_max (D-6)."""
    osc = Oscillator()
    model = ControlledModel(oscillator_model(osc), q=0, B=np.array([[1.0]]))
    ctrl = ObserverBasedController(
        model,
        design_7_4_1(),
        TrackingDesign(A1t=-5.0, A2t=-1.0, Q1t=5.0, Q2t=1.0),
        est,
        scalar_reference,
        u_max=u_max,
    )
    x0 = np.array([2.0, 2.0])
    s0 = ctrl.initial_state(x0[:1], [1.0], [0.0])

    def evaluate(t, s, x):
        return ctrl.evaluate(t, s, x[:1])

    def eps(t, x, u, sig):  # dy - dxhat_u - z
        return np.array([osc.f1(x[0], x[1])]) - sig["dxu"] - sig["z"]

    return Setup(lambda t, x, u: osc.rhs(x, u[0]), evaluate, x0, s0, h, 10.0, ctrl, eps)


def three_state_input_model(plant: ThreeStateInput) -> ControlledModel:
    """(8.61)-(8.67) with the plant's f1 (A-26), ``W_a = [1, 0]^T``, ``g1s = (1+y1^2)/(1+x2^2)``."""
    w1 = three_state_model().W1
    base = MeasuredModel(
        m=2,
        p=1,
        f1=lambda y, x2, t: plant.f1(y, x2[0]),
        W1=w1,
        W2s=lambda y, x2, t: np.array([[0.0], [plant.dh(x2[0])]]),
        Wa=lambda y, x2, t: np.array([[1.0], [0.0]]),
    )
    return ControlledModel(
        base, q=1, B=np.array([[1.0]]), g1s=lambda y, x2, t: np.array([[plant.gain(y[0], x2[0])]])
    )


def ch8_ex2(est: AivsdeGains = EST_8_5_1, h: float = 5e-5, cos_form: str = "cos2") -> Setup:
    """Example 8.5.2: K = -5 I, xhat1(0) = x1(0) (D-9), no saturation."""
    plant = ThreeStateInput(cos_form)
    design = ObserverDesign(
        A1=-35.0 * np.eye(2), A2=-500.0 * np.eye(2), Q1=35.0 * np.eye(2), Q2=160.0 * np.eye(2),
        K=-5.0 * np.eye(2),
    )  # fmt: skip
    tracking = TrackingDesign(A1t=-10.0 * np.eye(2), A2t=-10.0, Q1t=10.0 * np.eye(2), Q2t=10.0)
    ctrl = ObserverBasedController(
        three_state_input_model(plant), design, tracking, est, vector_reference
    )
    x0 = np.array([2.0, 2.0, -1.0])
    s0 = ctrl.initial_state(x0[:2], x0[:2], [0.0])

    def evaluate(t, s, x):
        return ctrl.evaluate(t, s, x[:2])

    def eps(t, x, u, sig):
        dy = plant.rhs(x, u)[:2]
        return dy + sig["omega"] - sig["dxu"] - sig["z"]

    return Setup(lambda t, x, u: plant.rhs(x, u), evaluate, x0, s0, h, 10.0, ctrl, eps)


EST_8_5_3 = AivsdeGains(k1=10.0, k2=15.0, kb=1.0, alpha_r=0.0, mu=0.2, kr0=2.0)
B_HELI = np.array([[1.0, 0.0], [0.0, -1.0], [0.0, 0.0]])


def J3(eta: np.ndarray) -> np.ndarray:
    """``J3 = J1 Lambda_2 J^-1`` (A-28: the printed (1,2) entry lacks a factor cos(phi))."""
    return J1(eta) @ heli.J_inv(eta)[:2]


def J1(eta: np.ndarray) -> np.ndarray:
    return heli.J(eta)[:2, :2]


def heli_law_8_5_3(tracking: TrackingDesign):
    """Control law (8.82)-(8.83) on the predictor (A-27), ``B_s = diag(1, -1)``."""
    Bs = np.diag([1.0, -1.0])
    A1t, A2t, P1t, P2t = tracking.A1t, tracking.A2t, tracking.P1t, tracking.P2t
    P2tinvP1t = np.linalg.solve(P2t, P1t)

    def law(t, sig):
        eta, xhat1, nuhat = sig["y"], sig["xhat1"], sig["xhat2"]
        yd, dyd, ddyd = sig["yd"], sig["dyd"], sig["ddyd"]
        Jm = heli.J(eta)
        j2 = Jm[:2, 2]
        W1s = sig["W1"][:2, :2]
        e1t = yd - xhat1[:2]
        e2t = Jm[:2, :2] @ nuhat[:2] + j2 * nuhat[2] - dyd + A1t @ e1t
        rdot = sig["W2inv_gamma"][2]
        br = (
            -W1s @ (sig["z"] + sig["dxu"])[:2]
            - J3(eta) @ sig["gamma"]
            - j2 * rdot
            + ddyd
            + A2t @ e2t
            - A1t @ (A1t @ e1t - e2t)
            + P2tinvP1t @ e1t
            - 0.5 * W1s @ W1s.T @ (P2t @ e2t)
        )
        sig["e1t"], sig["e2t"] = e1t, e2t
        return Bs @ np.linalg.solve(Jm[:2, :2], br)

    return law


def ch8_ex3(theta32: float = -0.02, h: float = 5e-4, etahat_offset_deg: float = 0.0) -> Setup:
    """Example 8.5.3: helicopter, y = eta, u in R^2, etahat0 = eta0 (D-10), nuhat0 = 1 deg/s."""
    plant = heli.Helicopter(Theta1=heli.theta1(theta32))
    model = ControlledModel(heli_model(), q=0, B=B_HELI)
    A1o = -np.diag([20.0, 10.0, 10.0])
    design = ObserverDesign(A1=A1o, A2=10 * A1o, Q1=-A1o, Q2=np.diag([80.0, 60, 60]), K=0.0)
    # the printed Q2t = 5 I contradicts A2t = -I, P2t = I/2; the law uses A and P only.
    tracking = TrackingDesign(
        A1t=-5.0 * np.eye(2), A2t=-np.eye(2), P1t=0.5 * np.eye(2), P2t=0.5 * np.eye(2)
    )
    ctrl = ObserverBasedController(
        model, design, tracking, EST_8_5_3, heli_reference, law2=heli_law_8_5_3(tracking)
    )
    eta0 = np.array([4.0, -27.0, 10.0]) * DEG
    x0 = np.concatenate([eta0, np.zeros(3)])
    s0 = ctrl.initial_state(eta0, eta0 + etahat_offset_deg * DEG, np.full(3, DEG))

    def evaluate(t, s, x):
        return ctrl.evaluate(t, s, x[:3])

    def eps(t, x, u, sig):
        return heli.J(x[:3]) @ x[3:] - sig["dxu"] - sig["z"]

    setup = Setup(lambda t, x, u: plant.rhs(x, u), evaluate, x0, s0, h, 30.0, ctrl, eps)
    setup.info = {"theta1_32": theta32}
    return setup


# --------------------------------------------------------------------------------------------
# Chapter 9
# --------------------------------------------------------------------------------------------

EST_9_5_1 = AivsdeGains(k1=5.0, k2=10.0, kb=5.0, alpha_r=0.0, mu=0.2, kr0=5.0)


def ch9_ex1(
    B: float = 5.0, extra_2x1: bool = False, u_max: float | None = 5.0, h: float = 1e-4
) -> Setup:
    """Example 9.5.1 (Corollaries 9.3.1/9.4.1): B = 5 (Fig. 9.2: 20, 40), u / B (A-33)."""
    osc = Oscillator(extra_2x1=extra_2x1)
    ctrl = PredictorController(
        corollary_predictor(1, 0, B2=[[B]]),
        PredictorDesign(A1=-10.0, A2=-20.0, Q1=10.0, Q2=3.0),
        TrackingDesign(A1t=-5.0, A2t=-1.0, Q1t=5.0, Q2t=1.0),
        EST_9_5_1,
        scalar_reference,
        alphas=(10.0, 10.0, 10.0),
        u_max=u_max,
    )
    x0 = np.array([2.0, 2.0])
    s0 = ctrl.initial_state(x0[:1], [1.0], [0.0])

    def evaluate(t, s, x):
        return ctrl.evaluate(t, s, x[:1])

    def eps(t, x, u, sig):
        return np.array([osc.f1(x[0], x[1])]) - sig["dxu"] - sig["z"]

    setup = Setup(lambda t, x, u: osc.rhs(x, u[0]), evaluate, x0, s0, h, 10.0, ctrl, eps)
    setup.info = {"B": B, "extra_2x1": extra_2x1}
    return setup


def ch9_ex2(est: AivsdeGains = EST_9_5_1, h: float = 5e-5) -> Setup:
    """Example 9.5.2: B1 = [4, 0]^T, B2 = [0, 2]^T, alphas 10, xhat1(0) = [1, 1], v(0) = 0."""
    plant = ThreeStateInput("cos2")
    ctrl = PredictorController(
        corollary_predictor(2, 1, B1s=[[4.0]], B2=[[0.0], [2.0]]),
        PredictorDesign(
            A1=-10.0 * np.eye(2), A2=-20.0 * np.eye(2), Q1=10.0 * np.eye(2), Q2=3.0 * np.eye(2)
        ),
        TrackingDesign(A1t=-10.0 * np.eye(2), A2t=-10.0, Q1t=10.0 * np.eye(2), Q2t=10.0),
        est,
        vector_reference,
        alphas=(10.0, 10.0, 10.0),
    )
    x0 = np.array([2.0, 2.0, -1.0])
    s0 = ctrl.initial_state(x0[:2], [1.0, 1.0], [0.0, 0.0])

    def evaluate(t, s, x):
        return ctrl.evaluate(t, s, x[:2])

    def eps(t, x, u, sig):
        return plant.rhs(x, u)[:2] - sig["dxu"] - sig["z"]

    return Setup(lambda t, x, u: plant.rhs(x, u), evaluate, x0, s0, h, 5.0, ctrl, eps)


def B_of_y(y, v, t):
    """``B(y) = [[1, -tan(theta) sin(phi)], [0, -cos(phi)]] = J1(eta) B_s`` of (9.85)-(9.91)."""
    ph, th = y[0], y[1]
    return np.array([[1.0, -math.tan(th) * math.sin(ph)], [0.0, -math.cos(ph)]])


def ch9_ex3(theta32: float = -0.02, h: float = 5e-4) -> Setup:
    """Example 9.5.3: helicopter with y = [phi, theta] only, xhat1(0) = y(0), v(0) = 1 deg/s."""
    plant = heli.Helicopter(Theta1=heli.theta1(theta32))
    A1o = -np.diag([20.0, 10.0])
    ctrl = PredictorController(
        corollary_predictor(2, 0, B2_of_y=B_of_y),
        PredictorDesign(A1=A1o, A2=2 * A1o, Q1=-A1o, Q2=3.0 * np.eye(2)),
        TrackingDesign(
            A1t=-5.0 * np.eye(2), A2t=-np.eye(2), P1t=0.5 * np.eye(2), P2t=0.5 * np.eye(2)
        ),
        EST_8_5_3,
        heli_reference,
        alphas=(10.0, 10.0, 10.0),
    )
    eta0 = np.array([4.0, -27.0, 10.0]) * DEG
    x0 = np.concatenate([eta0, np.zeros(3)])
    s0 = ctrl.initial_state(eta0[:2], eta0[:2], np.full(2, DEG))

    def evaluate(t, s, x):
        return ctrl.evaluate(t, s, x[:2])

    def eps(t, x, u, sig):
        return (heli.J(x[:3]) @ x[3:])[:2] - sig["dxu"] - sig["z"]

    setup = Setup(lambda t, x, u: plant.rhs(x, u), evaluate, x0, s0, h, 30.0, ctrl, eps)
    setup.info = {"theta1_32": theta32}
    return setup


def high_bandwidth(est: AivsdeGains, kb: float) -> AivsdeGains:
    """Spec D-18 "HB" diagnostic: ``k_b`` raised, ``tau_f = 0.2 ms``."""
    return replace(est, kb=kb, tau_f=2e-4)
