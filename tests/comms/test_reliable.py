"""Repair layer: acks + back-off re-broadcast deliver every decision once, and are counted."""

from refswarm.comms.inproc import InProcTransport
from refswarm.comms.link import LinkModel, LinkParameters, LossModel
from refswarm.comms.messages import Codec, Decision, run_key, run_tag
from refswarm.comms.reliable import ReliableChannel


def _team(loss, delay, n=4, seed=1):
    links = LinkModel(LinkParameters(delay, 0.0, LossModel("bernoulli", p=loss)), seed, 0.01)
    bus = InProcTransport(links)
    codec = Codec(run_key("r", seed), run_tag("r"))
    ids = set(range(1, n + 1))
    return bus, [ReliableChannel(bus.open_endpoint(i), codec, ids, 0.01) for i in sorted(ids)]


def _run(bus, chans, ticks):
    got = {c.me: [] for c in chans}
    for k in range(ticks):
        for c in chans:
            msgs, _ = c.poll(k)
            got[c.me] += msgs
            c.service(k)
    return got


def test_lossless_one_copy_and_one_ack_each():
    bus, chans = _team(0.0, 0.5)
    chans[0].send(Decision(1, chans[0].next_seq(), 2, 0), 0)
    got = _run(bus, chans, 300)
    assert all(len(got[i]) == 1 for i in (2, 3, 4))
    assert chans[0].counters.retransmissions == 0 and chans[0].unacknowledged == 0
    assert bus.stats.messages == 1 + 3 and bus.stats.bytes == 20 + 3 * 17  # ack sets of 17 B


def test_forty_percent_loss_still_delivers_everything_once():
    for seed in range(5):
        bus, chans = _team(0.4, 2.0, seed=seed)
        for j in range(3):
            chans[0].send(Decision(1, chans[0].next_seq(), 2, 100 * j), 100 * j)
        got = _run(bus, chans, 3000)
        for i in (2, 3, 4):
            assert sorted(m.seq for m in got[i]) == [1, 2, 3]
        assert chans[0].counters.retransmissions > 0
        # acks are lost too: the issuer may still be repairing a message everyone has
        assert chans[0].unacknowledged <= 1
