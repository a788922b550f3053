"""Aggregated acks, repair addressed to the non-acknowledging vehicles, the lead estimator."""

import pytest

from refswarm.comms.inproc import InProcTransport
from refswarm.comms.link import Cut, LinkModel, LinkParameters, LinkState, LossModel, parse_loss
from refswarm.comms.messages import Codec, Decision, Repair, run_key, run_tag
from refswarm.comms.reliable import LatencyEstimator, ReliableChannel

DT = 0.01


def _team(params, cuts=(), n=4, seed=1):
    links = LinkModel(params, seed, DT, cuts=cuts)
    bus = InProcTransport(links)
    codec = Codec(run_key("r", seed), run_tag("r"))
    ids = set(range(1, n + 1))
    chans = [ReliableChannel(bus.open_endpoint(i), codec, ids, DT) for i in sorted(ids)]
    return bus, codec, chans


def _spy(bus, codec) -> list:
    """Every frame the team publishes from now on, as ``(tick, sender, decoded message)``."""
    sent: list = []
    orig = bus._publish

    def spy(src, data, tick):
        sent.append((tick, src, codec.decode(data)))
        orig(src, data, tick)

    bus._publish = spy
    return sent


def _run(chans, ticks, t0=0):
    got = {c.me: [] for c in chans}
    for k in range(t0, t0 + ticks):
        for c in chans:
            msgs, _ = c.poll(k)
            got[c.me] += msgs
            c.service(k)
    return got


def test_repair_goes_only_to_the_vehicle_that_did_not_acknowledge():
    # 1 -> 3 is cut for the first 0.2 s: only vehicle 3 misses the decision
    cut = Cut(0.0, 0.2, frozenset({1}), frozenset({3}), one_way=True)
    bus, codec, chans = _team(LinkParameters(0.5), cuts=(cut,))
    sent = []
    orig = bus._publish

    def spy(src, data, tick):
        sent.append((src, codec.decode(data)))
        orig(src, data, tick)

    bus._publish = spy
    chans[0].send(Decision(1, chans[0].next_seq(), 2, 0), 0)
    got = _run(chans, 600)
    assert all(len(got[i]) == 1 for i in (2, 3, 4))
    repairs = [m for s, m in sent if isinstance(m, Repair)]
    assert repairs and all(r.to == (3,) for r in repairs)
    # one ack set from each receiver, none repeated by 2 and 4
    acks = [s for s, m in sent if type(m).__name__ == "AckSet"]
    assert sorted(acks) == [2, 3, 4]
    assert chans[0].unacknowledged == 0


def test_ack_sets_aggregate_the_messages_of_one_tick():
    bus, codec, chans = _team(LinkParameters(0.3))
    for _ in range(3):
        chans[0].send(Decision(1, chans[0].next_seq(), 2, 0), 0)
    _run(chans, 200)
    # three decisions, one ack set (17 + 2 x 4 B) per receiver
    assert bus.stats.by_kind["K"] == [3, 3 * 25]


def test_estimator_lead_is_latency_plus_the_copies_the_loss_needs():
    est = LatencyEstimator(miss=0.01, per="receiver")
    assert est.lead(50, 600) == 600  # nothing measured yet: the mission's maximum
    for lat in (200, 210, 190):
        est.add_latency(lat)
    for _ in range(10):
        est.add_outcome(0, 1)  # ten copies, none lost
    few = est.copies()
    for _ in range(10):
        est.add_outcome(2, 3)
    assert est.copies() > few
    assert est.lead(50, 10_000) == 210 + (est.copies() - 1) * 50 + 1
    assert est.lead(50, 300) == 300
    est.per = "decision"  # early copies half a round trip apart (211 ticks > 50)
    assert est.lead(50, 10_000) == 210 + (est.copies() - 1) * 211 + 1
    assert est.lead(500, 10_000) == 210 + (est.copies() - 1) * 500 + 1


def test_copies_count_the_uncertainty_of_the_loss_and_every_receiver():
    """The prior alone (mean 20 %) asked for 3 copies: at 40 % loss each of 3 receivers then
    missed all of them with probability 6.4 %, the decision missed one of them in 18 %
    (target-detection at 40 % / 2 s collided at seeds 7 and 24, its first decision sent before
    any ack).  The posterior predictive E[p^c] over the 3 receivers asks for 6."""
    assert LatencyEstimator(miss=0.02, per="receiver").copies(3) == 3  # at the prior's mean
    est = LatencyEstimator(miss=0.02, per="decision")
    assert abs(est.miss_all(3) - (1 / 5) * (2 / 6) * (3 / 7)) < 1e-12  # > 0.2^3 = 0.008
    assert est.copies(1) == 4 and est.copies(3) == 6
    assert 3 * est.miss_all(est.copies(3)) <= 0.02
    for _ in range(16):
        est.add_outcome(0, 1)  # a clean link: fewer copies
    assert est.copies(3) < 6
    for _ in range(16):
        est.add_outcome(2, 5)  # 40 % measured: 3 x 0.4^6 = 1.2 % <= 2 % < 3 x 0.4^5 = 3.1 %
    assert est.copies(3) == 6  # one receiver at 2 % (the old target) asked for 5


def test_time_based_gilbert_elliott_bursts_last_seconds_whatever_the_traffic():
    ge = parse_loss("ge:0.0,1.0,2s,8s")
    assert ge.kind == "gilbert_time" and abs(ge.mean_loss - 0.2) < 1e-12
    link = LinkState(LinkParameters(loss=ge), 4, 1, 2, DT)
    bad = [link.bad_at(k * DT) for k in range(200_000)]  # 2000 s in 10 ms steps
    # a sender that sends rarely sees the same bursts (the state is a function of time)
    other = LinkState(LinkParameters(loss=ge), 4, 1, 2, DT)
    for k in range(0, 200_000, 997):
        assert (other.arrival(k) is None) == bad[k]
    assert abs(sum(bad) / len(bad) - 0.2) < 0.05
    runs, r = [], 0
    for x in bad:
        if x:
            r += 1
        elif r:
            runs.append(r)
            r = 0
    assert 1.4 < sum(runs) / len(runs) * DT < 2.8  # mean burst about 2 s


def test_parse_loss_forms_and_errors():
    assert parse_loss("0.2") == LossModel("bernoulli", p=0.2)
    assert parse_loss("0") == LossModel()
    gm = parse_loss("gm:0.05,0.25,0,0.9")
    assert gm.kind == "gilbert" and gm.p_gb == 0.05
    for bad in ("1.5", "ge:1,2", "x", "ge:0.1,0.9,-1,3"):
        try:
            parse_loss(bad)
        except ValueError as exc:
            assert "bad loss" in str(exc)
        else:
            raise AssertionError(bad)


def test_a_cumulative_ack_settles_an_earlier_message_whose_acks_were_lost():
    """3 -> 1 is cut for 1.6 s: vehicle 3's ack of decision A (0.5 s) and its repeated ack of
    A's first repair (1.5 s) are lost.  Its ack of decision B (sent at 1.2 s, acked at 1.7 s)
    carries the cumulative flag (it holds every message of issuer 1 up to B), so the issuer
    stops repairing A at 2.2 s; before, A was repaired again at 3.0 s and acked at 4.0 s."""
    cut = Cut(0.0, 1.6, frozenset({3}), frozenset({1}), one_way=True)
    bus, codec, chans = _team(LinkParameters(0.5), cuts=(cut,))
    sent = _spy(bus, codec)
    a = Decision(1, chans[0].next_seq(), 2, 0)
    chans[0].send(a, 0)
    first = _run(chans, 120)
    chans[0].send(Decision(1, chans[0].next_seq(), 3, 120), 120)
    got = _run(chans, 130, t0=120)
    assert [len(first[i]) + len(got[i]) for i in (2, 3, 4)] == [2, 2, 2]
    assert chans[0].unacknowledged == 0  # at 2.5 s (old: A still waiting for vehicle 3)
    repairs_of_a = [t for t, s, m in sent if isinstance(m, Repair) and m.inner == a]
    assert repairs_of_a == [100]


def test_early_copies_before_any_latency_is_measured_leave_in_the_first_half_of_the_lead():
    """With no latency measured, the early copies of a decision stamped 600 ticks ahead are
    spread over the first 300 ticks, so that a copy sent last still arrives by the stamp on
    a link of up to 300 ticks (they once spread over the whole lead: a 2 s link could not
    deliver the last one in time)."""
    _, _, chans = _team(LinkParameters())
    ch = chans[0]
    ch.estimator.per = "receiver"
    assert ch.estimator.one_way is None
    to = {2, 3, 4}
    early, blind_only = ch._early_schedule(1000, 1600, to)
    assert len(early) == ch.estimator.copies(3) - 1 >= 2 and not blind_only
    assert all(1000 < k <= 1300 for k in early)
    ch.estimator.add_latency(200)  # once measured: the window is the stamp minus the latency
    assert max(ch._early_schedule(1000, 1600, to)[0]) <= 1400


def test_the_blind_link_counts_its_copies_for_the_whole_decision():
    """``lead_miss_per: blind`` (the default): copies no ack can inform are counted under the
    posterior predictive over every receiver (6 for the prior and 3 receivers), the others at
    the posterior mean (3).  Blind: no latency measured, or a round trip plus a last copy's
    way (3 D) longer than the longest lead."""
    est = LatencyEstimator(miss=0.02, lead_max=600)
    assert est.per == "blind" and est.blind and est.copies(3) == 6
    est.add_latency(100)  # a 1 s link: acks of the first copy are back after 2 s, in time
    # the mean's 3 copies, the lead long enough for the last one to follow the first acks
    assert not est.blind and est.copies(3) == 3 and est.lead(50, 600, 3) == 3 * 100 + 3
    est.add_latency(200)  # a 2 s link (the maximum of the samples): 3 D + 1 > 6 s
    assert est.blind and est.copies(3) == 6 and est.lead(50, 600, 3) == 200 + 5 * 50 + 1
    # no latency yet: the mean's 2 early copies in the first half of the 6 s lead, the
    # predictive's 3 more in its second third, each only while the link is still blind
    _, _, chans = _team(LinkParameters())
    early, blind_only = chans[0]._early_schedule(1000, 1600, {2, 3, 4})
    assert early == [1150, 1266, 1300, 1332, 1398] and blind_only == {1266, 1332, 1398}
    # 1 s measured: the last early copy leaves one round trip (2 D + 2) after the first, to
    # the receivers that have not acknowledged by then (the old lead, 201, sent all 3 unseen)
    chans[0].estimator.add_latency(100)
    chans[0].estimator.lead_max = 600
    lead = chans[0].lead_ticks(600)
    assert lead == 303 and chans[0]._early_schedule(0, lead, {2, 3, 4}) == ([101, 202], set())
    assert chans[0]._rto() == 202


@pytest.mark.parametrize(("delay", "copies"), [(2.0, 6), (0.5, 1)])
def test_copies_before_any_ack_go_on_only_while_no_ack_can_be_back(delay, copies):
    """No latency measured, a decision stamped 6 s ahead to 3 receivers, no loss.  Over a 2 s
    link no ack is back before the last copy that can arrive in time has left: all 6 copies
    go, blind (the old count, 3, missed one of 3 receivers 18 % of the time at 40 % loss).
    Over a 0.5 s link every ack is back after 1 s: the first copy is the only one."""
    bus, codec, chans = _team(LinkParameters(delay))
    sent = _spy(bus, codec)
    chans[0].estimator.lead_max = 600
    dec = Decision(1, chans[0].next_seq(), 2, 600)
    chans[0].send(dec, 0, due=600)
    got = _run(chans, 600)
    copies_of = [t for t, src, m in sent if m == dec or (isinstance(m, Repair) and m.inner == dec)]
    assert len(copies_of) == copies, copies_of
    assert all(t + delay / DT <= 600 for t in copies_of)  # each could arrive by the stamp
    assert all(len(got[i]) == 1 for i in (2, 3, 4))


def test_early_copies_leave_half_a_round_trip_apart_when_the_lead_allows():
    """Copy j + 2 then leaves after the acks of copy j are back: it goes only to the vehicles
    that have not acknowledged, and not at all once every one has."""
    _, _, chans = _team(LinkParameters())
    ch = chans[0]
    ch.estimator.per = "decision"
    ch.estimator.add_latency(100)
    assert ch._early_schedule(0, 10_000, {2, 3, 4})[0][:2] == [101, 202]
    # a lead too short for that: the copies share the window (at least copy_interval apart)
    assert ch._early_schedule(0, 400, {2, 3, 4})[0] == [60, 120, 180, 240, 300]


def test_a_teammate_relays_an_ack_the_issuer_lost():
    """4 -> 1 is cut for 10 s (a streak of lost acks, as at seeds 3 and 10 at 20 % loss):
    vehicle 1 repaired the decision to vehicle 4, which held it, every 1-4 s until the cut
    ended (35 B a copy, 17 B a repeated ack).  Vehicle 2 (the lowest id neither addressee nor
    issuer) heard 4's ack; the first copy addressed to 4 alone proves 1 did not, and 2 relays
    it (a 4 B marker and a 4 B entry in an ack set)."""
    cut = Cut(0.0, 10.0, frozenset({4}), frozenset({1}), one_way=True)
    bus, codec, chans = _team(LinkParameters(0.5), cuts=(cut,))
    sent = _spy(bus, codec)
    chans[0].send(Decision(1, chans[0].next_seq(), 2, 0), 0)
    got = _run(chans, 900)
    assert all(len(got[i]) == 1 for i in (2, 3, 4))
    assert chans[0].unacknowledged == 0  # settled long before the cut ends (9 s)
    to_4 = [t for t, s, m in sent if isinstance(m, Repair) and m.to == (4,)]
    assert len(to_4) == 1, to_4  # old: still unacknowledged at 9 s, a copy every 1-4 s
    relays = [m for t, s, m in sent if type(m).__name__ == "AckSet" and s == 2]
    assert any(e == (4, 0x01, 0) for m in relays for e in m.entries)


def test_early_copies_before_any_ack_can_return_are_the_message_itself():
    """An early copy sent within one round trip of the first names nobody: no ack is back
    yet, so it would name every addressee, and none of them can be asked to ack again.  It
    is the decision itself (30 B, not a 37 B repair); later copies are addressed repairs."""
    cut = Cut(0.0, 2.5, frozenset({1}), frozenset({3}), one_way=True)
    bus, codec, chans = _team(LinkParameters(1.0), cuts=(cut,))
    sent = []
    orig = bus._publish

    def spy(src, data, tick):
        sent.append((tick, src, len(data), codec.decode(data)))
        orig(src, data, tick)

    bus._publish = spy
    chans[0].estimator.add_latency(100)
    dec = Decision(1, chans[0].next_seq(), 2, 300, 0, (8.0, -27.0), (2, 3))
    chans[0].send(dec, 0, due=300)
    got = _run(chans, 700)
    assert all(len(got[i]) == 1 for i in (2, 3, 4))
    mine = [(t, n, m) for t, s, n, m in sent if s == 1]
    assert [(t, type(m).__name__) for t, _, m in mine[:3]] == [
        (0, "Decision"),
        (100, "Decision"),
        (200, "Decision"),
    ]
    assert mine[0][1] == mine[1][1] == mine[2][1] == 30
    later = [m for _, _, m in mine[3:]]
    assert later and all(isinstance(m, Repair) and m.to == (3,) for m in later)
    acks = [s for t, s, n, m in sent if type(m).__name__ == "AckSet"]
    assert sorted(acks) == [2, 3, 4]  # the plain copies asked nobody to ack again
