"""The pair list of the team-reference kernel is a cache: it skips only pairs whose term is
exactly zero, so the forces, and a replica's states, are the same bits whenever (and from
wherever) the list was built, and the vector path of long rows gives the bits of the scalar
per-pair form."""

import numpy as np
import pytest

from refswarm.agents.replica import Replica
from refswarm.dynamics import team_reference as tr
from tests.dynamics.test_team_kernel import _plan, random_team

N = 40  # above LIST_MIN_N: the listed, vectorised path


def _acc(X, des, params, beta, mask, obst, pref, plist):
    acc = np.empty((X.shape[0], params.dim))
    tr._acceleration(
        X,
        params.dim,
        np.ascontiguousarray(np.stack(des)),
        params.gains,
        params.packed,
        tr._beta_array(beta),
        mask,
        obst,
        pref,
        plist,
        tr.pair_scratch(X.shape[0]),
        acc,
    )
    return acc


@pytest.mark.parametrize(("dim", "limits", "damping"), [(2, False, False), (3, True, True)])
def test_a_stale_list_and_the_all_pairs_list_give_the_same_bits(dim, limits, damping):
    assert tr.LIST_MIN_N <= N
    rng = np.random.default_rng(11 + dim)
    params, X, obst = random_team(rng, N, dim, limits, damping, 3)
    active = rng.uniform(size=N) > 0.15
    mask = active[:, None] & active[None, :] & ~np.eye(N, dtype=bool)
    des = tuple(rng.normal(0.0, 1.0, (N, dim)) for _ in range(3))
    bmat = rng.uniform(0.3, 3.0, (N, N))
    bmat = 0.5 * (bmat + bmat.T)
    r = np.sqrt(tr._interaction_r2(params.packed))
    pos = X[:, :dim]
    for beta in (0.5, bmat):
        # every pair listed
        ref_all, all_pairs = tr.pair_list(N, dim)
        tr._build_pairs(np.ascontiguousarray(pos), np.inf, ref_all, all_pairs)
        want = _acc(X, des, params, beta, mask, obst, ref_all.copy(), all_pairs.copy())
        # a list built where the team was before: a common shift of 3 r_max plus a small
        # per-vehicle displacement inside the skin's margin, so the kernel keeps it
        old = pos + 3.0 * r + rng.uniform(-1.0, 1.0, pos.shape) * (0.2 * tr.PAIR_SKIN * r)
        pref, plist = tr.pair_list(N, dim)
        tr._build_pairs(old, ((1.0 + tr.PAIR_SKIN) * r) ** 2, pref, plist)
        kept = plist.copy()
        got = _acc(X, des, params, beta, mask, obst, pref, plist)
        assert np.array_equal(plist, kept)  # not rebuilt
        assert kept[N] < all_pairs[N]  # and it does skip pairs
        assert np.array_equal(got, want)
        # a fresh list (the kernel builds it from NaN)
        pref, plist = tr.pair_list(N, dim)
        assert np.array_equal(_acc(X, des, params, beta, mask, obst, pref, plist), want)
        assert np.array_equal(pref, pos)


def test_the_list_is_rebuilt_when_a_reference_leaves_the_margin():
    rng = np.random.default_rng(5)
    params, X, obst = random_team(rng, N, 2, False, False, 0)
    r = np.sqrt(tr._interaction_r2(params.packed))
    pos = np.ascontiguousarray(X[:, :2])
    pref, plist = tr.pair_list(N, 2)
    tr._refresh_pairs(pos, params.packed, pref, plist)
    built = pref.copy()
    moved = pos.copy()
    moved[7, 0] += 0.44 * tr.PAIR_SKIN * r  # inside the margin: kept
    tr._refresh_pairs(moved, params.packed, pref, plist)
    assert np.array_equal(pref, built)
    moved[7, 0] += 0.05 * tr.PAIR_SKIN * r  # beyond it (relative to the mean displacement)
    tr._refresh_pairs(moved, params.packed, pref, plist)
    assert np.array_equal(pref, moved)


def test_the_vector_rows_give_the_bits_of_the_scalar_per_pair_form():
    """Each long row of the listed kernel against the scalar per-pair form on the same list."""
    rng = np.random.default_rng(9)
    for dim, damp, shared in ((2, False, True), (2, True, False), (3, True, True)):
        params, X, _ = random_team(rng, N, dim, False, damp, 0)
        pos = np.ascontiguousarray(X[:, :dim])
        vel = np.ascontiguousarray(X[:, dim:])
        mask = ~np.eye(N, dtype=bool)
        mask[3, :] = mask[:, 3] = False
        bmat = rng.uniform(0.3, 3.0, (N, N))
        beta = np.full((1, 1), 0.5) if shared else 0.5 * (bmat + bmat.T)
        pref, plist = tr.pair_list(N, dim)
        tr._build_pairs(pos, np.inf, pref, plist)
        c, rd = (8.0, 4.0) if damp else (0.0, 1.0)
        got = np.zeros((N, dim))
        tr._pair_forces(pos, vel, -0.5, beta, 6.0, c, rd, mask, plist, tr.pair_scratch(N), got)
        want = np.zeros((N, dim))
        rc2 = 1.0 / 36.0
        rc6 = rc2**3
        b = beta[0, 0]
        long_rows = 0
        for i in range(N):
            s0, m = plist[i], plist[i + 1] - plist[i]
            long_rows += m >= tr.SHORT_ROW
            tr._short_row(
                i, s0, m, False, pos, vel, -0.5, beta, b, -0.5 * rc6 + b * rc6 * rc6, rc6,
                36.0, c, rd * rd, mask, plist, want,
            )  # fmt: skip
        assert long_rows > N // 2
        assert np.array_equal(got, want)


def test_replicas_with_different_list_histories_stay_bit_identical():
    """One replica from tick 0, one rebuilt from the log at tick 60 (a new list) and one whose
    list was built at a far-away team position: the same states, bit for bit."""
    rng = np.random.default_rng(21)
    plan = _plan(rng, N, 2, True, True, 3)
    a = Replica(plan, 200)
    a.advance_to(60)
    b = Replica(plan, 200)
    b.advance_to(60)
    b.rebuild()
    c = Replica(plan, 200)
    # a list built for the team 1 km away, jittered within the skin's margin: kept, then
    # rebuilt as the references move
    r = np.sqrt(tr._interaction_r2(plan.params.packed))
    far = plan.X0[:, :2] + 1e3 + rng.uniform(-1.0, 1.0, (N, 2)) * (0.2 * tr.PAIR_SKIN * r)
    tr._build_pairs(far, ((1.0 + tr.PAIR_SKIN) * r) ** 2, *c._pairs)
    for _ in range(60):
        c.step()
    for rep in (a, b, c):
        rep.advance_to(120)
    assert np.array_equal(a.X, b.X)
    assert np.array_equal(a.X, c.X)
    assert np.array_equal(a.acc, c.acc)
