"""What the dissertation prints or claims for each reproduction, and how its metrics are checked.

Each :class:`Claim` names the printed numbers or statements, the metric checks that compare
our run with them, and the verdict that holds when every check passes (and the run's own
``criteria`` hold): ``reproduced``, ``reproduced with a stated change`` (the change is named)
or ``not reproducible as printed`` (with the evidence).  A failed check turns any verdict into
``NOT reproduced`` in the gallery, so a regression cannot hide behind the table.  The
reasoning behind each change is in ``docs/`` (one page per chapter; see docs/reproductions.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

REPRODUCED = "reproduced"
CHANGED = "reproduced with a stated change"
NOT_AS_PRINTED = "not reproducible as printed"
EXTENSION = "extension (no printed counterpart)"


@dataclass(frozen=True)
class Check:
    """``metric`` (dotted path into metrics.json) ``op`` ``value``; ``printed`` for the table.

    ``op``: ``<=``, ``>=``, ``~`` (within ``tol`` of ``value``), ``true``, ``false``, ``set``
    (a number is there: the event happened).
    """

    metric: str
    op: str
    value: float | None = None
    printed: str = ""
    tol: float = 0.0


@dataclass(frozen=True)
class Claim:
    printed: str
    checks: tuple[Check, ...]
    verdict: str
    change: str = ""
    docs: str = ""
    extra: tuple[str, ...] = field(default_factory=tuple)


CH2 = "docs/ch02-saturation.md"
CH3 = "docs/ch03-quadrotor.md"
CH56 = "docs/ch05-06-marine.md"
CH79 = "docs/ch07-09-observers.md"

CLAIMS: dict[str, Claim] = {
    "ch2-lienard-regulation": Claim(
        "Figs 2.2-2.3: from x(0) = (1, 1) the state is regulated to 0 within 15 s, also with "
        "|u| <= 1 and |du/dt| <= 2 (case B).",
        (
            Check("main.max_abs_u", "<=", 1.0 + 1e-9, "|u| <= 1"),
            Check("main.max_abs_du", "<=", 2.0 + 1e-9, "|du/dt| <= 2"),
            Check("main.final_norm_x", "<=", 0.01, "regulated by 15 s"),
            Check("b.final_norm_x", "<=", 0.01, "case A regulated by 15 s"),
        ),
        CHANGED,
        "reference theta_ref = (-4, -1.6) with P, K solved from (2.7); the printed P, K "
        "correspond to theta_ref,2 = -1.68 (a lost digit)",
        CH2,
    ),
    "ch2-lienard-tracking": Claim(
        "Figs 2.4-2.5: 'perfect tracking in spite of the actuation constraint' of sin(pi t/5) "
        "with u_max = 0.6, du_max = 2 (case D).",
        (
            Check("main.max_abs_u", "<=", 0.6 + 1e-9, "|u| <= 0.6"),
            Check("main.max_abs_du", "<=", 2.0 + 1e-9, "|du/dt| <= 2"),
            Check("main.max_track_error_last_5s", "<=", 0.05, "tracking error, last 5 s"),
        ),
        REPRODUCED,
        docs=CH2,
    ),
    "ch2-lienard-excessive": Claim(
        "Fig. 2.6: u_max = 0.53 makes perfect tracking impossible; 'the control signal remains "
        "periodically saturated', with 'close agreement' with the desired trajectory 'as made "
        "possible by the saturation constraint'.",
        (
            Check("main.max_abs_u", "<=", 0.53 + 1e-9, "|u| <= 0.53"),
            Check("main.saturated_fraction", ">=", 0.1, "periodically saturated"),
            Check("main.max_plant_ref_error_last_5s", "<=", 0.05, "plant follows its reference"),
            Check("main.max_track_error_last_5s", "<=", 0.5, "close agreement with x_d, last 5 s"),
        ),
        NOT_AS_PRINTED,
        "the saturation and the plant-reference agreement are reproduced; the close agreement "
        "with x_d is not (no gain set of about 60 tried reaches it; the gains are not printed)",
        CH2,
    ),
    "ch2-lienard-unaware": Claim(
        "Fig. 2.7: without the modification of r the trajectory diverges (most visible in the "
        "first 5 s); Theorem 2.4.1 converges smoothly to the desired trajectory.",
        (
            Check(
                "b.first_time_norm_x_above_2_s", "<=", 5.0, "unaware law leaves [-2, 2] before 5 s"
            ),
            Check("b.diverged_at_s", "set", None, "unaware law diverges"),
            Check("main.max_track_error_last_5s", "<=", 0.1, "Thm 2.4.1 tracks"),
        ),
        REPRODUCED,
        docs=CH2,
    ),
    "ch2-spacecraft": Claim(
        "Figs 2.8-2.10: the rigid spacecraft is regulated 'in spite of the actuator saturation' "
        "(u_max = 1, du_max = 0.5); the unsaturated torques reach about -3 and -6..+2.",
        (
            Check("main.max_abs_u", "<=", 1.0 + 1e-9, "|u| <= 1"),
            Check("main.max_abs_du", "<=", 0.5 + 1e-9, "|du/dt| <= 0.5"),
            Check("main.final_norm_x", "<=", 0.05, "regulated by 20 s"),
            Check("b.max_abs_u", ">=", 1.5, "unsaturated torques exceed the limit"),
        ),
        REPRODUCED,
        docs=CH2,
    ),
    "ch2-mu-amplitude": Claim(
        "Fig. 2.11: with u_max = 0.94 the proposed law and the mu-modification of [33] give "
        "'very similar' results.",
        (
            Check("main.max_abs_u", "<=", 0.94 + 1e-9, "|u| <= 0.94"),
            Check("main.rms_track_error_10_50", "~", 0.288, "RMS error vs mu-mod's 0.288", 0.03),
        ),
        CHANGED,
        "the mu-modification of [33] is reconstructed from its paper (not printed in the "
        "dissertation); its RMS error is the reference value of the check",
        CH2,
    ),
    "ch2-mu-rate": Claim(
        "Fig. 2.12: adding du_max = 3 'significantly' degrades the mu-modification; the "
        "proposed controller's degradation is 'marginal'.",
        (
            Check("main.max_abs_du", "<=", 3.0 + 1e-9, "|du/dt| <= 3"),
            Check(
                "main.rms_track_error_10_50",
                "<=",
                0.2809 * 1.1,
                "proposed: RMS <= 1.1 x Fig. 2.11 (0.281)",
            ),
            Check(
                "b.rms_track_error_10_50",
                ">=",
                0.2883 * 1.5,
                "mu-mod: RMS >= 1.5 x Fig. 2.11 (0.288)",
            ),
        ),
        NOT_AS_PRINTED,
        "the proposed law's marginal degradation is reproduced; the mu-modification of [33] "
        "(reconstructed: not printed in the dissertation) degrades by about 5 %, not "
        "'significantly'",
        CH2,
    ),
    "ch3-quadrotor": Claim(
        "Fig. 3.2: roll, pitch, yaw 'converge rapidly and smoothly' to +-15, -+15, +-7.5 deg at "
        "0.1 Hz; the altitude goes from +10 m to -10 m, with the parameters unknown.",
        (
            Check("att_err_max_deg_t_ge_2", "<=", 0.25, "attitude error after 2 s (deg)"),
            Check("z_err_max_m_t_ge_2", "<=", 0.15, "altitude error after 2 s (m)"),
            Check("peak_angle_deg", "<=", 23.0, "no angle beyond its initial 22.5 deg"),
        ),
        CHANGED,
        "adaptation gain Gamma2 = 1e-6 I12 instead of the printed I12, which makes the "
        "adaptive mode 1e4-1e11 rad/s (Scenario B)",
        CH3,
    ),
    "ch3-quadrotor-known": Claim(
        "Fig. 3.2 with the true parameters (Scenario A): the same convergence.",
        (
            Check("att_err_max_deg_t_ge_2", "<=", 0.1, "attitude error after 2 s (deg)"),
            Check("z_err_max_m_t_ge_2", "<=", 0.05, "altitude error after 2 s (m)"),
            Check("table_dev_att_deg", "<=", 0.05, "reference table (deg)"),
            Check("table_dev_z_m", "<=", 0.02, "reference table (m)"),
        ),
        REPRODUCED,
        docs=CH3,
    ),
    "ch3-quadrotor-position": Claim(
        "Not in the dissertation: a flyable quadrotor on a circle with PWM limits and 30 % "
        "mass error.",
        (Check("pos_err_max_m_t_ge_10", "<=", 0.05, "position error after 10 s (m)"),),
        EXTENSION,
        docs=CH3,
    ),
    "ch5-internal-dynamics": Claim(
        "Fig. 5.1: the zero dynamics are a saddle below a_s and stable above it; a_s from (5.30).",
        (
            Check("a_s_l1", "~", 0.19640, "a_s (l = 1)", 5e-5),
            Check("a_s_l05", "~", 0.24040, "a_s (l = 0.5)", 5e-5),
            Check("stable_above_a_s_l1", "true", None, "stable above a_s"),
            Check("saddle_below_a_s_l1", "true", None, "saddle below a_s"),
        ),
        CHANGED,
        "the linearisation (5.26)-(5.29) is re-derived: the printed second Jacobian row has "
        "the wrong sign and l*d_l3 + d_l23 for l*d_l23 + d_l3, so the text's 'both "
        "eigenvalues positive below a_s' cannot hold; the printed eigenvalues are also plotted",
        CH56,
    ),
    "ch6-direct-circle": Claim(
        "Fig. 6.1: 'the tracking performance is excellent', e_d -> a = 2.25, bounded controls.",
        (
            Check("e_d_final", "~", 2.25, "e_d at 120 s (m)", 0.05),
            Check("beta_final", "~", 0.0, "beta at 120 s (rad)", 0.05),
            Check("literal_lambda_I2.diverged", "true", None, "literal Lambda = I2 diverges"),
        ),
        CHANGED,
        "vehicle [110] is unknown: SQUID-2 (l = 1) instead; Lambda = -I2 (the printed I2 "
        "diverges within 1 s)",
        CH56,
    ),
    "ch6-direct-octomorphic": Claim(
        "Fig. 6.2: the same law on the figure-eight (6.14).",
        (
            Check("e_d_final", "~", 2.25, "e_d at 250 s (m)", 0.05),
            Check("literal_lambda_I2.diverged", "true", None, "literal Lambda = I2 diverges"),
        ),
        CHANGED,
        "SQUID-2 instead of the unknown vehicle; Lambda = -I2",
        CH56,
    ),
    "ch6-dsc-circle": Claim(
        "Figs 6.3-6.4: with DSC, e_d -> 0.6, beta -> 0, u > 0 and |tau| <= 18 N.",
        (
            Check(
                "open_targets.AC-B4", "true", None, "Figure 6.3 behaviour (e_d -> 0.6, |tau| <= 18)"
            ),
        ),
        NOT_AS_PRINTED,
        "",
        CH56,
        extra=("e_d_final", "tau1_range", "tau2_range"),
    ),
    "ch6-indirect-circle": Claim(
        "Figs 6.5-6.8: the indirect law with the partial-state predictor tracks the circle, "
        "e_d -> a = 0.2.",
        (
            Check("e_d_final", "~", 0.2, "e_d at 60 s (m)", 0.01),
            Check("beta_final", "~", 0.0, "beta at 60 s (rad)", 0.01),
        ),
        CHANGED,
        "theta22(0) = +0.1 (the printed -0.1 is inconsistent with the projection set); "
        "saturation limits chosen (the text gives none)",
        CH56,
    ),
    "ch6-indirect-octomorphic": Claim(
        "Figs 6.9-6.10: 'behaviour is similar', smooth convergence on the figure-eight with a = 0.2.",
        (
            Check("open_targets.AC-C10", "true", None, "u > 0 on [40, 60] s with a = 0.2"),
            Check("a_0.3.e_d_final", "~", 0.3, "a = 0.3 sensitivity run: e_d (m)", 0.005),
        ),
        NOT_AS_PRINTED,
        "with a = 0.2 as printed the run enters a saturated limit cycle at t = 17 s (a - a_s "
        "= 0.0036); with a = 0.3 it is smooth",
        CH56,
    ),
    "ch7-ex1": Claim(
        "Example 7.4.1: epsilon < 0.38, V enters D (bound 0.019) by about 0.19 s, "
        "estimate overshoot about 3.7.",
        (
            Check("bound_D_eps_0p38", "~", 0.019, "bound of D", 0.001),
            Check("t_enter_D", "~", 0.19, "V enters D (s)", 0.02),
            Check("xhat2_peak", "~", 3.7, "overshoot", 0.1),
        ),
        REPRODUCED,
        docs=CH79,
    ),
    "ch7-ex2": Claim(
        "Example 7.4.2 (m = 2 > p = 1): the observer converges (Figs 7.4-7.5).",
        (),
        CHANGED,
        "exponent 3 and '+' sign instead of the printed exponent 2 and '-' (two typos); the "
        "run as printed is kept for comparison",
        CH79,
    ),
    "ch7-ex3": Claim(
        "Example 7.4.3: 3-DOF helicopter observer, Figs 7.6-7.7.",
        (),
        NOT_AS_PRINTED,
        "the input tau(t) is not printed: a true-state PD input is used, so the observer "
        "structure is tested but the figures cannot be; Theta1(3,2) = -20 as printed is "
        "doubtful (-0.02 also run)",
        CH79,
    ),
    "ch7-quantized": Claim(
        "Section 7.5, Fig. 7.8: with quantised encoders the filter improves the velocity "
        "estimate (about 0.4 vs 2 deg/s).",
        (),
        CHANGED,
        "the experiment's measured data are not available: a simulated plant, and a chosen "
        "filter placement, initial conditions and sampling",
        CH79,
    ),
    "ch8-ex1": Claim(
        "Example 8.5.1: observer-based tracking converges (Figs 8.2-8.4).",
        (),
        CHANGED,
        "u_max not printed (5 chosen)",
        CH79,
    ),
    "ch8-ex2": Claim(
        "Example 8.5.2 (q = 1): tracking with the AIVSDE estimator (Figs 8.5-8.8).",
        (),
        NOT_AS_PRINTED,
        "with the printed estimator gains the loop is bounded but poor (f1 copy error, cos^2 "
        "typo); a high-bandwidth estimator reproduces the figures qualitatively",
        CH79,
    ),
    "ch8-ex3": Claim(
        "Example 8.5.3: helicopter output feedback, Figs 8.9-8.12.",
        (),
        CHANGED,
        "phi, theta as printed; psi, r and p match the figures only with Theta1(3,2) = -0.02 "
        "instead of the printed -20",
        CH79,
    ),
    "ch9-ex1": Claim(
        "Example 9.5.1: the model-free predictor tracks (Figs 9.1-9.3).",
        (),
        REPRODUCED,
        docs=CH79,
    ),
    "ch9-ex2": Claim(
        "Example 9.5.2 (q = 1): the predictor with the AIVSDE estimator (Figs 9.4-9.5).",
        (),
        NOT_AS_PRINTED,
        "the printed estimator gains are insufficient in our reading: R1 fails; a "
        "high-bandwidth estimator (kb = 100) works",
        CH79,
    ),
    "ch9-ex3": Claim(
        "Example 9.5.3: helicopter, y = (phi, theta): tracking below 0.01 deg after 5 s, u "
        "within the range of Fig. 9.7.",
        (),
        REPRODUCED,
        docs=CH79,
    ),
}
