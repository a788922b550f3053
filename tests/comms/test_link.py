"""Link impairment: delay, jitter, Bernoulli and Gilbert-Elliott loss, seeded."""

import numpy as np

from refswarm.comms.link import LinkModel, LinkParameters, LinkState, LossModel


def _arrivals(params, n=20000, seed=3):
    st = LinkState(params, seed, 1, 2, 0.01)
    return [st.arrival(k) for k in range(n)]


def test_delay_and_jitter_bounds_and_minimum_one_tick():
    arr = _arrivals(LinkParameters(0.5, 0.2), 2000)
    lat = np.array([a - k for k, a in enumerate(arr)])
    assert lat.min() >= 50 and lat.max() <= 70 and lat.std() > 3
    assert all(a - k == 1 for k, a in enumerate(_arrivals(LinkParameters(0.0), 100)))


def test_bernoulli_loss_rate():
    arr = _arrivals(LinkParameters(loss=LossModel("bernoulli", p=0.4)))
    rate = sum(a is None for a in arr) / len(arr)
    assert abs(rate - 0.4) < 0.015


def _mean_burst(arr):
    lost = np.array([a is None for a in arr])
    bursts, run = [], 0
    for x in lost:
        if x:
            run += 1
        elif run:
            bursts.append(run)
            run = 0
    return np.mean(bursts)


def test_gilbert_elliott_is_bursty_with_the_stationary_loss_rate():
    ge = LossModel("gilbert", p_gb=0.05, p_bg=0.25, loss_good=0.0, loss_bad=0.9)
    arr = _arrivals(LinkParameters(loss=ge))
    rate = sum(a is None for a in arr) / len(arr)
    assert abs(rate - ge.mean_loss) < 0.03
    bern = _arrivals(LinkParameters(loss=LossModel("bernoulli", p=ge.mean_loss)))
    assert _mean_burst(arr) > 2.0 * _mean_burst(bern)


def test_seeded_per_link_and_deterministic():
    a = LinkModel(LinkParameters(0.1, 0.5, LossModel("bernoulli", p=0.3)), 5, 0.01)
    b = LinkModel(LinkParameters(0.1, 0.5, LossModel("bernoulli", p=0.3)), 5, 0.01)
    ra = [a.arrival(1, 2, k) for k in range(300)]
    assert ra == [b.arrival(1, 2, k) for k in range(300)]
    assert ra != [a.arrival(1, 3, k) for k in range(300)]
