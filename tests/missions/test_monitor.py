"""The compiled per-tick monitor against the numpy form it replaced: separations, close pairs
(collisions counted once per approach), obstacle clearance, target distances, tracking error
and the first detection, over random 2-D and 3-D ticks with dead vehicles and near misses."""

from types import SimpleNamespace

import numpy as np
import pytest

from refswarm.missions.runner import Monitor, _truth_kernel, observe


def numpy_observe(scn, mon, k, tail_from, rows):  # the form before the kernel, verbatim
    d = scn.plan.dim
    pos = rows[:, :d]
    sp = rows[:, d : 2 * d]
    alive = rows[:, 2 * d] > 0.5
    t = k * scn.plan.dt
    if alive.sum() >= 2:
        P = pos[alive]
        diff = P[:, None, :] - P[None, :, :]
        dist = np.sqrt(np.sum(diff * diff, axis=-1))
        np.fill_diagonal(dist, np.inf)
        m = float(dist.min())
        if m < mon.min_sep:
            mon.min_sep, mon.min_sep_t = m, t
        if k >= tail_from:
            mon.final_sep = min(mon.final_sep, m)
        idx = np.flatnonzero(alive)
        close = {
            (int(idx[a]), int(idx[b]))
            for a, b in zip(*np.nonzero(dist < mon.safety), strict=True)
            if a < b
        }
        mon.collisions += len(close - mon.close_pairs)
        mon.close_pairs = close
    obst = scn.plan.obstacles
    if obst.shape[0]:
        dd = np.sqrt(np.sum((pos[alive][:, None, :] - obst[None, :, :]) ** 2, axis=-1))
        if dd.size:
            mon.min_clear = min(mon.min_clear, float(dd.min()))
    for tg in scn.targets:
        dist = np.linalg.norm(pos - tg.position[None, : pos.shape[1]], axis=1)
        mon.target_min[tg.index] = np.minimum(mon.target_min[tg.index], dist)
    if mon.first_detection_s is None and np.any(rows[:, 2 * d + 1] > 0):
        mon.first_detection_s = t
    for j in np.flatnonzero(alive):
        e = pos[j] - sp[j]
        mon.track_sq += float(e @ e)
        mon.track_count += 1


@pytest.mark.parametrize("dim", [2, 3])
def test_compiled_monitor_equals_the_numpy_form(dim):
    assert _truth_kernel is not None
    rng = np.random.default_rng(dim)
    n = 7
    targets = [SimpleNamespace(index=j, position=rng.uniform(-5, 5, 3)) for j in range(2)]
    plan = SimpleNamespace(dim=dim, dt=0.01, obstacles=rng.uniform(-5, 5, (3, dim)))
    scn = SimpleNamespace(plan=plan, targets=targets)
    new, old = Monitor(n, 2, 1.0), Monitor(n, 2, 1.0)
    pos = rng.uniform(-4, 4, (n, dim))
    for k in range(300):
        pos = pos + rng.normal(0.0, 0.3, (n, dim))
        rows = np.zeros((n, 2 * dim + 2))
        rows[:, :dim] = pos
        rows[:, dim : 2 * dim] = pos + rng.normal(0.0, 0.1, (n, dim))
        rows[:, 2 * dim] = (rng.uniform(size=n) > (0.2 if k % 50 else 0.9)).astype(float)
        rows[:, 2 * dim + 1] = float(k > 120 and rng.uniform() < 0.1)
        observe(scn, new, k, 200, rows)
        numpy_observe(scn, old, k, 200, rows)
        assert new.close_pairs == old.close_pairs and new.collisions == old.collisions
    assert old.collisions >= 2  # near misses happened, and were counted once per approach
    for name in ("min_sep", "min_sep_t", "final_sep", "min_clear", "first_detection_s"):
        assert getattr(new, name) == pytest.approx(getattr(old, name), rel=1e-12), name
    assert new.track_sq == pytest.approx(old.track_sq, rel=1e-12)
    assert new.track_count == old.track_count
    np.testing.assert_allclose(new.target_min, old.target_min, rtol=1e-12)
