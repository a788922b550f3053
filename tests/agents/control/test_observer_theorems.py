"""Theorem-consistency criteria (HARD): AC-7.0, AC-7.4.2-d, AC-8.0, AC-9.0, AC-9.5.1-c.

Along simulated trajectories the closed-form error dynamics of Theorems 7.3.1, 8.3.1, 8.4.1 and
Corollary 9.4.1 must hold pointwise with the measured estimator error eps(t) (known in
simulation): finite differences of the logged errors are compared with the right-hand sides.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from refswarm.missions.reproduce import ch7_9_setups as S


def _fd(t, a):
    """Central differences of the rows of ``a`` at the interior samples."""
    return (a[2:] - a[:-2]) / (t[2:] - t[:-2])[:, None]


def _rel(err, ref):
    return float(np.max(np.abs(err)) / max(1e-12, np.max(np.abs(ref))))


def test_ac70_theorem_731_identities_example_741():
    st = S.ch7_ex1(h=1e-4)
    res = S.run(st, 0.4, sample=st.h)
    d, osc = st.ctrl.d, S.Oscillator()
    t, L = res.t, res.log
    e1, e2, eps = L["e1"], L["e2"], L["eps"]
    W1 = osc.w1(res.x[:, 0], L["xhat2"][:, 0])[:, None]
    rhs1 = (d.A1[0, 0] + d.D[0, 0]) * e1 - e2 + eps
    p1, p2 = d.P1[0, 0], d.P2[0, 0]
    rhs2 = p1 / p2 * e1 + d.A2[0, 0] * e2 + W1 * (eps - 0.5 * W1 * p2 * e2) + d.A1[0, 0] * eps
    sel = slice(int(0.03 / st.h), None)
    for lhs, rhs in ((_fd(t, e1), rhs1[1:-1]), (_fd(t, e2), rhs2[1:-1])):
        assert _rel((lhs - rhs)[sel], rhs[sel]) < 2e-3


def test_ac742d_theorem_731_identities_with_omega_example_742():
    st = S.ch7_ex2(h=1e-4)
    res = S.run(st, 0.3, sample=st.h)
    d, model = st.ctrl.d, S.three_state_model()
    t, L = res.t, res.log
    e1, e2, eps = L["e1"], L["e2"], L["eps"]
    P2iP1 = np.linalg.solve(d.P2, d.P1)
    rhs1 = e1 @ (d.A1 + d.D).T - e2 + eps
    rhs2 = np.empty_like(e2)
    for k in range(t.size):
        W1 = model.W1(res.x[k, :2], None, 0)
        rhs2[k] = (
            P2iP1 @ e1[k] + d.A2 @ e2[k] + W1 @ (eps[k] - 0.5 * W1.T @ d.P2 @ e2[k]) + d.A1 @ eps[k]
        )
    sel = slice(int(0.03 / st.h), None)
    assert _rel((_fd(t, e1) - rhs1[1:-1])[sel], rhs1[1:-1][sel]) < 2e-3
    assert _rel((_fd(t, e2) - rhs2[1:-1])[sel], rhs2[1:-1][sel]) < 2e-3
    # omega is driven (C-1) and must be logged
    assert np.max(np.abs(L["omega"])) > 1.0


def test_ac80_theorems_831_841_identities_example_851_unsaturated():
    st = S.ch8_ex1(u_max=None, h=5e-5)
    res = S.run(st, 0.15, sample=st.h)
    d, tr, osc = st.ctrl.d, st.ctrl.tr, S.Oscillator()
    t, L = res.t, res.log
    W1 = osc.w1(res.x[:, 0], L["xhat2"][:, 0])[:, None]
    eps = L["eps"]
    e1o, e2o, e1t, e2t = L["e1o"], L["e2o"], L["e1t"], L["e2t"]
    a1, a2 = d.A1[0, 0], d.A2[0, 0]
    p1, p2, p1t, p2t = d.P1[0, 0], d.P2[0, 0], tr.P1t[0, 0], tr.P2t[0, 0]
    a1t, a2t = tr.A1t[0, 0], tr.A2t[0, 0]
    checks = [
        (e1o, a1 * e1o - e2o + eps),
        (e2o, p1 / p2 * e1o + a2 * e2o - W1 * (0.5 * W1 * p2 * e2o - eps) + a1 * eps),
        (e1t, a1t * e1t - e2t),
        (e2t, p1t / p2t * e1t + a2t * e2t - 0.5 * W1 * W1 * p2t * e2t + W1 * eps),
    ]
    sel = slice(int(0.02 / st.h), None)
    assert np.max(np.abs(L["u"])) > 50  # the unsaturated hidden-loop spike (C-2)
    for e, rhs in checks:
        assert _rel((_fd(t, e) - rhs[1:-1])[sel], rhs[1:-1][sel]) < 5e-3


def _closed_loop_matrix(tr):
    m = tr.A1t.shape[0]
    Lb = np.eye(m)[m - tr.A2t.shape[0] :]
    return np.block([[tr.A1t, -Lb.T], [np.linalg.solve(tr.P2t, Lb @ tr.P1t), tr.A2t]])


def test_ac90_corollary_941_exponential_tracking_example_953():
    st = S.ch9_ex3(h=1e-3)
    res = S.run(st, 3.0, sample=0.01)
    A = _closed_loop_matrix(st.ctrl.tr)
    E = np.hstack([res.log["e1t"], res.log["e2t"]])
    assert np.max(np.real(np.linalg.eigvals(A))) < -1.0
    k0 = int(round(0.2 / 0.01))
    pred = np.array([expm(A * (tt - res.t[k0])) @ E[k0] for tt in res.t[k0:]])
    assert np.max(np.abs(pred - E[k0:])) < 1e-6 * max(1e-3, np.max(np.abs(E[k0])))
    assert np.max(np.abs(E[-1])) < 0.05 * np.max(np.abs(E[k0]))


@pytest.mark.parametrize("form", ["tilde", "literal"])
def test_aivsde_forms_run(form):
    from dataclasses import replace

    st = S.ch7_ex1(est=replace(S.EST_7_4_1, form=form), h=2e-4)
    res = S.run(st, 0.7)
    assert res.diverged is None
    assert np.max(np.abs(res.log["eps"][res.t >= 0.5])) < 0.38
