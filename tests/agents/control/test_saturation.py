"""The sigma* table of (2.70)-(2.71) and the exact inverse of (2.73) (docs/ch02-saturation.md §6.1 D6)."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from refswarm.agents.control.saturation import (
    clip_amplitude,
    limit_rate,
    reshape_reference,
    sigma_star,
)


def test_sigma_star_table():
    u_max, du_max = 1.0, 2.0
    # on the boundary, pushing outward: 0
    assert sigma_star(np.array([1.0]), np.array([0.5]), u_max, du_max)[0] == 0.0
    assert sigma_star(np.array([-1.0]), np.array([-0.5]), u_max, du_max)[0] == 0.0
    # on the boundary, pushing inward within the rate bound: 1
    assert sigma_star(np.array([1.0]), np.array([-1.5]), u_max, du_max)[0] == 1.0
    # interior, rate exceeded: du_max / |w|
    assert sigma_star(np.array([0.2]), np.array([-8.0]), u_max, du_max)[0] == 0.25
    # w = 0 gives 1 (F35)
    assert sigma_star(np.array([1.0]), np.array([0.0]), u_max, du_max)[0] == 1.0
    # no rate bound: sigma* = sigma
    assert sigma_star(np.array([0.3]), np.array([1e6]), u_max, np.inf)[0] == 1.0
    assert sigma_star(np.array([1.0]), np.array([1e6]), u_max, np.inf)[0] == 0.0


@given(
    st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    st.lists(st.floats(-100, 100), min_size=3, max_size=3),
)
def test_limited_rate_respects_both_bounds(u, w):
    u, w = np.clip(np.array(u), -1.0, 1.0), np.array(w)
    du = limit_rate(u, w, 1.0, 2.0)
    assert np.all(np.abs(du) <= 2.0 + 1e-12)
    on_edge_out = (np.abs(u) >= 1.0) & (u * w > 0)
    assert np.all(du[on_edge_out] == 0.0)
    assert np.all(np.sign(du) * np.sign(w) >= 0)


def test_reshaped_reference_is_the_exact_affine_inverse():
    rng = np.random.default_rng(1)
    M = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    c = rng.normal(size=3)
    r_d = rng.normal(size=3)
    w = c + M @ r_d
    w_sat = limit_rate(np.zeros(3), w, 1.0, 0.5)
    r = reshape_reference(r_d, w, w_sat, np.linalg.inv(M))
    assert np.max(np.abs(c + M @ r - w_sat)) < 1e-12
    # no limit active: r is r_d to the bit
    assert np.array_equal(reshape_reference(r_d, w, w.copy(), np.linalg.inv(M)), r_d)


def test_clip_amplitude():
    assert np.array_equal(clip_amplitude(np.array([1.2, -3.0, 0.1]), 1.0), [1.0, -1.0, 0.1])
    u = np.array([5.0])
    assert clip_amplitude(u, np.inf) is u
