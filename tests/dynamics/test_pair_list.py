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


def test_unmasked_rows_are_flagged_and_skip_the_mask_with_the_same_bits():
    """A call's mask is read once (:func:`_flag_full_rows`): rows whose pairs ``j > i`` are
    all unmasked skip it; flagged or not, the forces are the scalar per-pair form's bits."""
    rng = np.random.default_rng(17)
    params, X, _ = random_team(rng, N, 2, False, False, 0)  # the fast row: 2-D, shared beta
    pos = np.ascontiguousarray(X[:, :2])
    vel = np.zeros_like(pos)
    beta = np.full((1, 1), 0.5)
    mask = ~np.eye(N, dtype=bool)
    mask[5, :] = mask[:, 5] = False  # vehicle 5 lost
    mask[20, 31] = mask[31, 20] = False  # and one pair masked
    pref, plist = tr.pair_list(N, 2)
    tr._build_pairs(pos, ((1.0 + tr.PAIR_SKIN) * 6.0) ** 2, pref, plist)
    flagged = tr.pair_scratch(N)
    tr._flag_full_rows(mask, flagged)
    want_flags = np.ones(N)
    want_flags[:6] = 0.0  # every row up to 5 has the lost vehicle as a partner
    want_flags[20] = 0.0
    assert np.array_equal(flagged[tr._FULL_ROW], want_flags)
    got = np.zeros((N, 2))
    tr._pair_forces(pos, vel, -0.5, beta, 6.0, 0.0, 1.0, mask, plist, flagged, got)
    unflagged = np.zeros((N, 2))
    tr._pair_forces(pos, vel, -0.5, beta, 6.0, 0.0, 1.0, mask, plist, tr.pair_scratch(N), unflagged)
    want = np.zeros((N, 2))
    rc6 = (1.0 / 36.0) ** 3
    for i in range(N):
        s0, m = plist[i], plist[i + 1] - plist[i]
        tr._short_row(
            i, s0, m, False, pos, vel, -0.5, beta, 0.5, -0.5 * rc6 + 0.5 * rc6 * rc6, rc6,
            36.0, 0.0, 1.0, mask, plist, want,
        )  # fmt: skip
    long_flagged = sum(
        want_flags[i] == 1.0 and plist[i + 1] - plist[i] >= tr.SHORT_ROW for i in range(N)
    )
    assert long_flagged > N // 4
    assert np.array_equal(got, want)
    assert np.array_equal(unflagged, want)
    # a flag on a row that has a masked pair would add that pair: the flags matter
    wrong = flagged.copy()
    wrong[tr._FULL_ROW, 20] = 1.0
    bad = np.zeros((N, 2))
    tr._pair_forces(pos, vel, -0.5, beta, 6.0, 0.0, 1.0, mask, plist, wrong, bad)
    assert not np.array_equal(bad, want)


def test_replica_steps_equal_the_unflagged_step_kernel_bit_for_bit():
    """``team_steps`` (flags its unmasked rows) against ``rk4_kernel`` (reads the mask on every
    row), on the fast row's team with a lost vehicle: the same states, bit for bit."""
    rng = np.random.default_rng(23)
    plan = _plan(rng, N, 2, False, False, 2)
    rep = Replica(plan, 50)
    M = rep.state
    M.active[7] = False
    M._refresh()
    h = plan.dt
    X = plan.X0.copy()
    for k in range(20):
        times = (k * h, k * h + 0.5 * h, (k + 1) * h)
        des = np.ascontiguousarray(np.stack([np.stack(M.desired(t)) for t in times]))
        betas = np.stack([tr._beta_array(M.beta(t)) for t in times])
        X, acc = tr.team_rk4_step(X, h, des, plan.params, betas, M.pair_mask, plan.obstacles)
        rep.step()
        assert np.array_equal(rep.X, X)
        assert np.array_equal(rep.acc, acc)
