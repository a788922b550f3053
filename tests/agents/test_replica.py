"""The replica: late decisions by rewind give the same bits; stale ones are flagged."""

import numpy as np
import pytest

from refswarm.agents.replica import DUPLICATE, PENDING, REPLAYED, STALE, Replica
from refswarm.comms.messages import Decision
from tests.dynamics.test_team_reference import _plan


def test_late_decision_is_applied_as_of_its_stamp_bit_for_bit():
    plan = _plan()
    on_time = Replica(plan, 3000)
    late = Replica(plan, 3000)
    dec = Decision(1, 1, 2, 1500)
    on_time.advance_to(1500)
    assert on_time.insert(dec) == PENDING
    on_time.advance_to(2500)
    late.advance_to(2000)  # the decision arrives 5 s after its stamp
    before = late.X.copy()
    assert late.insert(dec) == REPLAYED
    assert late.k == 2000
    assert np.max(np.abs(before - late.X)) > 0.5  # the delay mattered (spec: 0.87 m)
    late.advance_to(2500)
    assert np.array_equal(on_time.X, late.X)
    assert np.array_equal(on_time.history(0, 2500), late.history(0, 2500))
    assert late.insert(dec) == DUPLICATE


def test_decisions_in_any_arrival_order_give_the_same_state():
    plan = _plan()
    d1 = Decision(1, 1, 2, 800)
    d2 = Decision(2, 1, 2, 600)  # a guarded repeat of task 2 (once per ref): no effect
    a, b = Replica(plan, 3000), Replica(plan, 3000)
    a.advance_to(1000)
    a.insert(d1)
    a.insert(d2)
    b.advance_to(1200)
    b.insert(d2)
    b.insert(d1)
    a.advance_to(1500)
    b.advance_to(1500)
    assert np.array_equal(a.X, b.X)
    assert [d.key for d in a.log] == [d.key for d in b.log] == [(2, 1), (1, 1)]


def test_stale_decision_is_not_applied_and_raises_the_flag():
    rep = Replica(_plan(), 100)
    rep.advance_to(500)
    X = rep.X.copy()
    assert rep.insert(Decision(1, 1, 2, 300)) == STALE
    assert rep.diverged and rep.stale == 1
    assert np.array_equal(X, rep.X)
    with pytest.raises(KeyError):
        rep.state_at(350)


def test_a_small_discrepancy_never_heals():
    """Spec §4.5: the cloud's orientation is neutral, so agreement cannot come from waiting."""
    plan = _plan()
    X0b = plan.X0.copy()
    X0b[0, :2] += [0.041, 0.041]  # 5.8 cm
    from dataclasses import replace

    a = Replica(plan, 10)
    b = Replica(replace(plan, X0=X0b), 10)
    gaps = []
    for k in range(500, 4001, 500):
        a.advance_to(k)
        b.advance_to(k)
        gaps.append(float(np.max(np.linalg.norm(a.X[:, :2] - b.X[:, :2], axis=1))))
    # measured: 4.3 mm at 5 s, then 1.936 mm from 20 s on, constant to 1e-9 m (the spec's
    # 9.4 mm is for its own configuration; this plan settles at 1.94 mm)
    assert all(1.9e-3 < g < 2.0e-3 for g in gaps[3:])  # from t = 20 s to 40 s
    assert abs(gaps[-1] - gaps[3]) < 1e-6  # constant: it does not heal
    # the digest tells the two apart, and an independent replica of the same plan agrees
    twin = Replica(plan, 10)
    twin.advance_to(4000)
    assert twin.digest() == a.digest() and a.digest() != b.digest()


def test_a_deep_copy_continues_bit_for_bit_and_replays_from_its_history():
    """The checkpoint of a speculative batch is a deep copy: copied before the ring has
    wrapped (its unwritten slots are not copied) and after, it goes on like the original,
    also when a late decision rewinds it into the copied history."""
    import copy

    plan = _plan()
    for k_copy in (400, 3500):  # before and after the 3001-slot ring wraps
        a = Replica(plan, 3000)
        a.advance_to(k_copy)
        b = copy.deepcopy(a)
        assert b._hist is not a._hist and np.shares_memory(b.X, b._hist)
        dec = Decision(1, 1, 2, k_copy - 300)  # late: both rewind 300 ticks
        for rep in (a, b):
            assert rep.insert(dec) == REPLAYED
            rep.advance_to(k_copy + 200)
        assert np.array_equal(a.X, b.X)
        assert np.array_equal(
            a.history(k_copy - 350, k_copy + 200), b.history(k_copy - 350, k_copy + 200)
        )


@pytest.mark.parametrize("k_copy", [400, 2990, 3500])  # before, across and after the wrap
@pytest.mark.parametrize("late", [300, 3000])  # a replay into the history; one to its oldest tick
def test_a_checkpoint_sharing_the_ring_is_put_back_by_the_journal(k_copy, late):
    """The checkpoint of a speculative batch shares the history ring: the live replica
    journals the slots it overwrites (a batch, a replay deep into the history) and a rollback
    writes them back, so the checkpoint goes on bit for bit like a replica never touched."""
    import copy

    plan = _plan()
    live, twin = Replica(plan, 3000), Replica(plan, 3000)
    live.advance_to(k_copy)
    twin.advance_to(k_copy)
    saved = copy.deepcopy(live, {id(live._hist): live._hist})
    assert saved._hist is live._hist
    live.journal()
    for _ in range(20):  # a speculative batch, tick by tick, then a late decision
        live.step()
    stamp = max(0, live.k - late)
    assert live.insert(Decision(1, 1, 2, stamp)) == REPLAYED
    live.advance_to(live.k + 30)
    assert not np.array_equal(
        live.history(k_copy - 100, k_copy), twin.history(k_copy - 100, k_copy)
    )
    live.undo_journal()  # the rollback
    lo = max(0, k_copy - 3000)
    assert np.array_equal(saved.history(lo, k_copy), twin.history(lo, k_copy))
    for rep in (saved, twin):  # the re-run, with the decision now on time for both
        rep.insert(Decision(1, 1, 2, k_copy + 10))
        rep.advance_to(k_copy + 200)
    assert np.array_equal(saved.X, twin.X)
    lo = max(0, k_copy + 200 - 3000)
    assert np.array_equal(saved.history(lo, k_copy + 200), twin.history(lo, k_copy + 200))
