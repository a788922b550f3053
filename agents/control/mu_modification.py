"""Positive µ-modification MRAC under input constraints: the comparison baseline of Ex. 2.5.3.

The dissertation compares its Theorem 2.3.1/2.4.1 controller with "the µ-modification
technique developed in [33]" (Section 2.5, Example 2.5.3, Figures 2.11-2.12) and says that the
scalar plant (2.79) "is considered in [33]" and that its Fig. 1.a is replicated.  The extracted
text holds neither the bibliography nor the algorithm (spec ch. 2, flags F16, F26, §7 item 12).

Source
------
[33] is the positive µ-modification of E. Lavretsky and N. Hovakimyan:

* "Positive µ-modification for stable adaptation in the presence of input constraints",
  Proc. American Control Conference, Boston, 2004;
* "Stable adaptation in the presence of input constraints", Systems & Control Letters 56 (2007);
* "Stable adaptation in the presence of actuator constraints with flight control applications",
  J. Guidance, Control, and Dynamics 30(2), 2007;
* E. Lavretsky and K. A. Wise, *Robust and Adaptive Control*, Springer 2013 (MRAC design
  extensions).

**None of these texts could be retrieved here** (the public corpora available to this project
return only citations of them).  What follows is therefore a *reconstruction* of the published
architecture from its well-known structure, not a transcription; its equation numbers are this
module's own, (M1)-(M7).  Every element below is marked **[structure]** (the architecture as it
is generally described: matched-uncertainty plant, µ-modified command with a reduced limit
``u_max - delta``, reference model driven by the control deficit through an adapted gain) or
**[derived]** (worked out here so that the Lyapunov argument closes) or **[guessed]** (a number
the source would give and that could not be found).

Plant class (matched uncertainty, scalar input)
-----------------------------------------------
(M1)  ``dx/dt = a x + b lam (u - theta*^T Phi(x))``, with ``a``, ``lam > 0`` and ``theta*``
unknown, ``b`` known (here 1) and ``Phi`` a known regressor.  [structure]
Example 2.5.3's plant (2.79)
``dx = th1 x + th2 x^3 - th3 exp(-10(x+1/2)^2) - th4 exp(-10(x-1/2)^2) + th5 sin 2x + th6 u``
maps to it with ``b = 1``, ``lam = th6``, ``a = th1``,
``Phi(x) = [x^3, -exp(-10(x+1/2)^2), -exp(-10(x-1/2)^2), sin 2x]`` (the last four entries of
the dissertation's F(x), (2.82)) and ``theta* = -[th2, th3, th4, th5] / th6``.  The controller is never given these values.

Control
-------
(M2)  unconstrained adaptive command ``v = kx x + kr r + theta^T Phi(x)``;  [structure]
(M3)  µ-modified command, with the reduced limit ``u_d = u_max - delta``,
      ``u_c = (v + mu u_d sat(v / u_d)) / (1 + mu)``;  [structure]
      it equals ``v`` while ``|v| <= u_d`` and tends to ``u_d sgn v`` (inside the actuator's
      limit) as ``mu -> inf``; ``|u_c| <= u_max`` whenever ``|v| <= u_max + mu delta``.
(M4)  applied control (the actuator model the method is designed for)
      ``u = u_max sat(u_c / u_max)``, control deficit ``du_def = u - v``.  [structure]

Reference model and adaptive laws
---------------------------------
(M5)  ``dx_ref/dt = a_ref x_ref + b_ref (r + ku du_def)``, ``a_ref < 0``.  [structure]
(M6)  with ``e = x - x_ref`` and ``p = q / (-2 a_ref)`` (the scalar Lyapunov equation
      ``2 a_ref p = -q``):
      ``dkx/dt = -g_x x e p b``, ``dkr/dt = -g_r r e p b``,
      ``dtheta/dt = -G_theta Phi(x) e p b``, ``dku/dt = g_u du_def e p b_ref``.  [derived]
(M7)  Lyapunov function ``V = p e^2 + lam (dkx^2/g_x + dkr^2/g_r + dth^T G^-1 dth)
      + dku^2 / g_u`` with ``dk = k - k*``, ``kx* = (a_ref - a)/(b lam)``,
      ``kr* = b_ref/(b lam)``, ``ku* = b lam / b_ref``; then ``dV/dt = -q e^2`` along (M1)-(M6)
      whenever the plant really receives ``u`` of (M4).  [derived]

(M7) makes ``e -> 0`` (x tracks the *modified* reference model); how far ``x_ref`` departs from
the unmodified one is what µ and delta shape.  The stability region of the source (bounded
signals for an open-loop unstable plant only from a bounded set of initial conditions, for µ
large enough) is not re-derived here.

Parameters used for Example 2.5.3 (``MuModDesign`` defaults)
-------------------------------------------------------------
=========================  ==========  =====================================================
``a_ref``, ``b_ref``       -6, 6       [guessed] the dissertation's A_r, B_r of Ex. 2.5.3
``b``                      1           [guessed] nominal input direction, so lam = th6 = 2
``q``                      1.2288      [guessed] gives p = 0.1024, the dissertation's P
``g_x, g_r, G_theta, g_u`` 15.5         [guessed] the dissertation's Gamma of Ex. 2.5.3
``mu``                     10          [guessed]
``delta``                  0.05 u_max  [guessed]
``u_max``                  0.94        dissertation, Ex. 2.5.3
initial estimates          kx = 0, kr = 5, theta = 0, ku = 0; x_ref(0) = x(0) = 0
                                       [guessed] after the dissertation's Theta_r(0) = 5
``r(t)``                   ``(dx_d/dt - a_ref x_d)/b_ref`` (exact inversion, as docs/ch02-saturation.md §3.6)
=========================  ==========  =====================================================

Rate limits
-----------
The µ-modification knows the amplitude limit only.  To impose ``du_max`` on it (Fig. 2.12) the
plant is driven by a rate-limited actuator *state* ``u_a`` after the µ-modified command:
``du_a/dt = clip(w_a (u_max sat(u_c/u_max) - u_a), -du_max, du_max)`` with ``w_a = 200 rad/s``
(a 5-ms servo that becomes a pure rate limiter when the command moves faster than ``du_max``);
see :class:`RateLimitedActuator`.  The controller does not know about it: its deficit (M4) and
adaptive laws keep using its own static actuator model ``u_max sat(u_c/u_max)``.  With
``measured_deficit=True`` (an option, not the source's method) the deficit uses the measured
actuator position ``u_a`` instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

Regressor = Callable[[float], Sequence[float]]


def sat(v: float, limit: float) -> float:
    """``limit * sat(v / limit)``: ``v`` clipped to ``[-limit, limit]`` (inf: identity)."""
    if v > limit:
        return limit
    if v < -limit:
        return -limit
    return v


def mu_modified_command(v: float, u_max: float, mu: float, delta: float) -> float:
    """µ-modified command (M3): ``(v + mu u_d sat(v/u_d)) / (1 + mu)``, ``u_d = u_max - delta``.

    Equals ``v`` while ``|v| <= u_d``; ``mu = 0`` returns ``v``; ``mu -> inf`` gives
    ``sat(v, u_d)``.
    """
    if not math.isfinite(u_max):
        return v
    u_d = u_max - delta
    if -u_d <= v <= u_d:
        return v  # the same value as the formula, but bit-exact
    return (v + mu * sat(v, u_d)) / (1.0 + mu)


@dataclass(frozen=True)
class MuModDesign:
    """Design data of the µ-modification controller (M2)-(M6); see the module docstring.

    ``s`` is the regressor length; gains are scalars (times identity).
    """

    regressor: Regressor
    s: int
    u_max: float
    a_ref: float = -6.0
    b_ref: float = 6.0
    b: float = 1.0
    q: float = 1.2288
    gamma_x: float = 15.5
    gamma_r: float = 15.5
    gamma_theta: float = 15.5
    gamma_u: float = 15.5
    mu: float = 10.0
    delta_fraction: float = 0.05

    def __post_init__(self) -> None:
        if not self.a_ref < 0.0:
            raise ValueError(f"reference model must be stable: a_ref = {self.a_ref} is not < 0")
        if not self.u_max > 0.0:
            raise ValueError(f"u_max must be positive, got {self.u_max}")
        for name in ("q", "gamma_x", "gamma_r", "gamma_theta", "gamma_u"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.mu < 0.0:
            raise ValueError(f"mu must be >= 0, got {self.mu}")
        if not 0.0 <= self.delta_fraction < 1.0:
            raise ValueError(f"delta_fraction must be in [0, 1), got {self.delta_fraction}")

    @property
    def p(self) -> float:
        """Solution of the scalar Lyapunov equation ``2 a_ref p = -q``."""
        return self.q / (-2.0 * self.a_ref)

    @property
    def delta(self) -> float:
        return self.delta_fraction * self.u_max if math.isfinite(self.u_max) else 0.0


@dataclass(frozen=True)
class MuModInitial:
    """Initial reference state and estimates ``(x_ref, kx, kr, theta, ku)``."""

    x_ref: float = 0.0
    kx: float = 0.0
    kr: float = 5.0
    theta: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    ku: float = 0.0


class MuModController:
    """The µ-modification controller: state ``xc = [x_ref, kx, kr, theta (s), ku]``."""

    def __init__(self, design: MuModDesign, initial: MuModInitial | None = None) -> None:
        initial = initial or MuModInitial(theta=(0.0,) * design.s)
        if len(initial.theta) != design.s:
            raise ValueError(
                f"initial theta has {len(initial.theta)} entries, the regressor has s = {design.s}"
            )
        self.design = design
        self.initial = initial
        self.n_states = 4 + design.s

    def initial_state(self) -> np.ndarray:
        ini = self.initial
        return np.array([ini.x_ref, ini.kx, ini.kr, *ini.theta, ini.ku], dtype=float)

    def commands(self, xc: np.ndarray, x: float, r: float) -> tuple[float, float, float]:
        """``(v, u_c, u)`` of (M2)-(M4) for plant state ``x`` and reference input ``r``."""
        d = self.design
        phi = d.regressor(x)
        th = xc[3 : 3 + d.s]
        v = xc[1] * x + xc[2] * r + math.fsum(th[i] * phi[i] for i in range(d.s))
        u_c = mu_modified_command(v, d.u_max, d.mu, d.delta)
        return v, u_c, sat(u_c, d.u_max)

    def derivative_into(
        self, out: np.ndarray, xc: np.ndarray, x: float, r: float, u_seen: float | None = None
    ) -> tuple[float, float, float]:
        """Write ``dxc/dt`` of (M5)-(M6) into ``out``; return ``(v, u_c, u)``.

        ``u_seen`` is the applied control the controller uses in its deficit; by default its
        own static model ``u`` of (M4).
        """
        d = self.design
        phi = d.regressor(x)
        s = d.s
        th = xc[3 : 3 + s]
        v = xc[1] * x + xc[2] * r
        for i in range(s):
            v += th[i] * phi[i]
        u_c = mu_modified_command(v, d.u_max, d.mu, d.delta)
        u = sat(u_c, d.u_max)
        deficit = (u if u_seen is None else u_seen) - v
        x_ref = xc[0]
        ku = xc[3 + s]
        e = x - x_ref
        epb = e * d.p * d.b
        out[0] = d.a_ref * x_ref + d.b_ref * (r + ku * deficit)
        out[1] = -d.gamma_x * x * epb
        out[2] = -d.gamma_r * r * epb
        g = -d.gamma_theta * epb
        for i in range(s):
            out[3 + i] = g * phi[i]
        out[3 + s] = d.gamma_u * deficit * e * d.p * d.b_ref
        return v, u_c, u


@dataclass(frozen=True)
class RateLimitedActuator:
    """Actuator state with rate limit: ``du_a/dt = clip(w_a (cmd - u_a), ±du_max)``.

    ``cmd`` is already amplitude-limited, so ``|u_a| <= u_max`` is invariant; a post-step clip
    removes RK4 round-off beyond it.
    """

    du_max: float
    bandwidth: float = 200.0

    def __post_init__(self) -> None:
        if not self.du_max > 0.0:
            raise ValueError(f"du_max must be positive, got {self.du_max}")
        if not self.bandwidth > 0.0:
            raise ValueError(f"bandwidth must be positive, got {self.bandwidth}")

    def rate(self, u_a: float, cmd: float) -> float:
        return sat(self.bandwidth * (cmd - u_a), self.du_max)


# ------------------------------------------------------------------ Example 2.5.3 regressor
def scalar_example_regressor(x: float) -> tuple[float, float, float, float]:
    """``Phi(x) = [x^3, -exp(-10(x+1/2)^2), -exp(-10(x-1/2)^2), sin 2x]`` (from (2.82))."""
    return (
        x * x * x,
        -math.exp(-10.0 * (x + 0.5) ** 2),
        -math.exp(-10.0 * (x - 0.5) ** 2),
        math.sin(2.0 * x),
    )


def example_design(u_max: float = 0.94, **overrides) -> MuModDesign:
    """The µ-modification design used for Example 2.5.3 (parameters in the module docstring)."""
    return MuModDesign(regressor=scalar_example_regressor, s=4, u_max=u_max, **overrides)


def ideal_parameters(theta: Sequence[float], design: MuModDesign) -> dict[str, float | tuple]:
    """Ideal ``kx*, kr*, theta*, ku*`` of (M7) for plant (2.79) with true ``theta`` (tests only)."""
    th = theta
    lam = th[5]
    bl = design.b * lam
    return {
        "kx": (design.a_ref - th[0]) / bl,
        "kr": design.b_ref / bl,
        "theta": tuple(-np.array(th[1:5]) / lam),
        "ku": bl / design.b_ref,
    }
