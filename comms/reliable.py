"""Repair over a lossy link: aggregated acks, addressed repair, a measured lead (docs/ch10-cooperative.md §4.7).

A reliable message (a global decision or a local report) is broadcast once.  Every further
copy is a :class:`refswarm.comms.messages.Repair` addressed only to the vehicles that have not
acknowledged it yet, so the others neither act on it nor answer it
(docs/reliable-delivery.md):

* a decision stamped ahead of now (a lead, ``due``) gets *early copies* every
  ``copy_interval`` while a copy can still arrive by its stamp (send tick + the measured
  one-way latency <= stamp; in the first half of the lead while no latency is measured);
  how many: for the whole decision where no ack can inform them (a *blind* link), for one
  receiver at the mean loss where the last copy can follow the first acks
  (:meth:`LatencyEstimator.blind`, ``lead_miss_per: blind``, the default);
* after that (and for messages without a stamp ahead) a copy is due one retransmission
  timeout after the previous one, doubling up to ``max_interval``; the first timeout is the
  measured round trip (``2 x`` the one-way latency estimate + one tick), never less than
  ``first_retry``.  At the history horizon it raises a divergence flag (``give_ups``) but
  keeps repairing at the longest interval until the addressee acknowledges or is lost: a
  vehicle cut off for longer than the history gets it late and rebuilds (catch-up).
* a decision a lost teammate has not acknowledged (or that was sent while it was lost) is
  *parked* for it; when it is present again (:meth:`ReliableChannel.rejoin`) repair to it
  resumes with those decisions.

A receiver acknowledges every new message it received in a tick with ONE
:class:`refswarm.comms.messages.AckSet` (aggregated), stamped with its tick; the entry of a
repeated ack carries the :data:`REACK` flag, and an entry whose seq is at or below the
receiver's contiguous watermark for that issuer (it holds every message of the issuer from
seq 1 on) carries the :data:`CUMULATIVE` flag: it also acknowledges every earlier message of
that issuer, so one ack that gets through settles the earlier ones whose acks were lost.  A duplicate is
answered only when it is a repair addressed to the receiver and sent after the receiver's
last ack could have reached the issuer (copy tick - last ack tick >= the copy's own one-way
latency): that copy proves the ack was lost.  Unaddressed and plain duplicates are silent.
A vehicle that hears a repair addressed to a teammate whose ack it overheard before the copy
left (the same test) relays that ack in its next ack set (:data:`RELAY` marker; the lowest
id that is neither addressee nor issuer): a streak of losses on one link no longer buys a
repair cycle per lost ack.  Early copies sent before any ack can be back (within one
retransmission timeout of the first) are the message itself, not a repair naming everyone.

The channel measures, from the ticks carried by ack sets and repairs (the time base is
shared, docs/ch10-cooperative.md §4.3 rule 1), the one-way link latency and the loss of its copies, and derives
the lead of ``lead_s: auto`` decisions (:meth:`LatencyEstimator.lead`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from refswarm.comms.messages import (
    KIND_DECISION,
    KIND_REPORT,
    Ack,
    AckSet,
    AuthenticationError,
    Checksum,
    Codec,
    Decision,
    MessageError,
    Repair,
    Report,
    unwrap16,
)
from refswarm.comms.transport import Endpoint, Presence

#: Default probability that a receiver misses every early copy (the target of the lead).
LEAD_MISS = 0.02
#: Flag on an ack-set entry's kind byte: a repeated ack (the first one was lost).
REACK = 0x80
#: Flag on an ack-set entry's kind byte: the sender holds every message of that issuer up to
#: this seq (cumulative; bit 5 is clear in both message kinds, "D" and "R").
CUMULATIVE = 0x20
#: Kind byte of an ack-set marker entry ``(holder, RELAY, 0)``: the entries after it, up to the
#: next marker, are acks *heard from* ``holder`` and relayed (its own ack set did not reach
#: the issuer, whose repair copy addressed to it proves so).
RELAY = 0x01
#: How many vehicles relay one ack (the lowest ids that are neither addressee nor issuer).
RELAYERS = 1
#: Prior of the loss estimate: Beta(1, 4) (mean 0.2) before any copy's fate is known.
LOSS_PRIOR = (1.0, 4.0)
#: Most copies a lead asks for (the prior alone and 2 % over 3 receivers ask for 6).
MAX_COPIES = 16


@dataclass
class LatencyEstimator:
    """One-way latency and copy loss measured by one vehicle; the lead they imply.

    * latency: the last ``window`` one-way samples (arrival tick - send tick of an ack set,
      of a repair copy, of a report's first copy); the estimate is their maximum (with 16
      samples, about the 94th percentile);
    * loss: when the first ack of a message from vehicle ``v`` arrives, stamped ``a``, the
      copies sent to ``v`` at ticks ``<= a - min latency`` could have arrived, and one did:
      ``c - 1`` losses in ``c`` trials.  Estimate: posterior mean with the prior
      :data:`LOSS_PRIOR` over the last ``window`` outcomes.
    """

    window: int = 16
    miss: float = LEAD_MISS
    #: "receiver": the posterior mean's miss for one receiver (fewer bytes); "decision": the
    #: posterior predictive over every receiver, early copies half a round trip apart;
    #: "blind": "receiver" where an ack can still inform a copy, "decision" for the copies
    #: no ack can inform (:meth:`blind`)
    per: str = "blind"
    lead_max: int = 0  # ticks; 0: never blind by the link (only while latency is unknown)
    latency: deque = field(default_factory=deque)
    outcomes: deque = field(default_factory=deque)  # (lost, trials)

    def add_latency(self, ticks: int) -> None:
        self.latency.append(max(1, int(ticks)))
        while len(self.latency) > self.window:
            self.latency.popleft()

    def add_outcome(self, lost: int, trials: int) -> None:
        self.outcomes.append((lost, trials))
        while len(self.outcomes) > self.window:
            self.outcomes.popleft()

    @property
    def one_way(self) -> int | None:
        return max(self.latency) if self.latency else None

    @property
    def min_latency(self) -> int:
        return min(self.latency) if self.latency else 1

    @property
    def loss(self) -> float:
        a, b = LOSS_PRIOR
        lost = sum(x for x, _ in self.outcomes)
        trials = sum(t for _, t in self.outcomes)
        return (lost + a) / (trials + a + b)

    def miss_all(self, c: int) -> float:
        """Posterior predictive probability that one receiver misses ``c`` independent copies:
        ``E[p^c]`` under Beta(a, b) is ``prod_{i<c} (a + i) / (a + b + i)``.  With few
        outcomes it is well above ``mean^c`` (the prior alone: 2.9 % for 3 copies, not 0.8 %)."""
        a, b = LOSS_PRIOR
        lost = sum(x for x, _ in self.outcomes)
        trials = sum(t for _, t in self.outcomes)
        a, b = a + lost, b + trials - lost
        out = 1.0
        for i in range(c):
            out *= (a + i) / (a + b + i)
        return out

    def copies(self, receivers: int = 1) -> int:
        """Copies so that one receiver misses them all with probability <= ``miss`` at the
        posterior mean loss (``per="receiver"``), or so that the decision misses any of its
        ``receivers`` with probability <= ``miss`` under the posterior predictive
        (``per="decision"``, union bound over the receivers); ``per="blind"``: the second
        while the link is :meth:`blind`, else the first."""
        if self.per == "receiver" or (self.per == "blind" and not self.blind):
            return self.mean_copies()
        return self.predictive_copies(receivers)

    def mean_copies(self) -> int:
        p = min(self.loss, 0.95)
        return max(1, math.ceil(math.log(self.miss) / math.log(p) - 1e-9))

    def predictive_copies(self, receivers: int = 1) -> int:
        target = self.miss / max(1, receivers)
        c = 1
        while c < MAX_COPIES and self.miss_all(c) > target:
            c += 1
        return c

    @property
    def blind(self) -> bool:
        """No ack can come back in time to tell which receivers still need a copy: the
        latency is unknown, or a round trip plus the last copy's way (3 D) does not fit in the
        longest lead.  Every early copy then goes to every receiver unseen, so (``per="blind"``)
        they are counted for the whole decision, under the predictive (docs/reliable-delivery.md)."""
        d = self.one_way
        return d is None or (self.lead_max > 0 and 3 * d + 1 > self.lead_max)

    def lead(self, copy_interval: int, lead_max: int, receivers: int = 1) -> int:
        """Lead (ticks) of a decision: one-way latency + (copies - 1) copy intervals, at most
        ``lead_max``; ``lead_max`` while no latency has been measured."""
        d = self.one_way
        if d is None:
            return lead_max
        gap = copy_interval if self.per != "decision" else max(copy_interval, d + 1)
        lead = d + (self.copies(receivers) - 1) * gap + 1
        if self.per == "blind" and not self.blind:
            # room for the last early copy after the first copy's acks are back (one round
            # trip, 2 D + 2 ticks): it goes only to the receivers that have not acknowledged
            lead = max(lead, 3 * d + 3)
        return min(lead_max, lead)


@dataclass
class _Pending:
    msg: Decision | Report
    kind: int
    waiting: set[int]
    copies: list[int]  # send ticks of every copy
    next_tick: int
    interval: int
    deadline: int
    early: list[int]  # ticks of the early copies still to send
    acked: set[int] = field(default_factory=set)
    #: ticks of early copies sent only if the link is still blind when they are due
    blind_only: set[int] = field(default_factory=set)
    flagged: bool = False


@dataclass
class ChannelCounters:
    """What the repair layer saw (rejections are per copy received)."""

    rejected_forged: int = 0
    rejected_malformed: int = 0
    rejected_replayed: int = 0  # counted by a transport that can tell (the Zenoh frame)
    duplicates: int = 0
    retransmissions: int = 0
    early_copies: int = 0
    acks_sent: int = 0
    give_ups: int = 0
    lost_peers: list[int] = field(default_factory=list)


class ReliableChannel:
    """Reliable team messaging for one vehicle on top of an :class:`Endpoint`."""

    def __init__(
        self,
        endpoint: Endpoint,
        codec: Codec,
        members: set[int],
        dt: float,
        *,
        first_retry_s: float = 1.0,
        max_interval_s: float = 4.0,
        give_up_s: float = 30.0,
        reack_s: float = 2.0,
        copy_interval_s: float = 0.5,
        lead_miss: float = LEAD_MISS,
        lead_miss_per: str = "blind",
    ) -> None:
        self.ep = endpoint
        self.codec = codec
        self.me = endpoint.vehicle_id
        self.members = set(members) - {self.me}
        self.team = frozenset(self.members)
        self._parked: dict[int, list[Decision]] = {}  # lost vehicle -> my decisions it lacks
        self.dt = dt
        self._first = max(1, math.ceil(first_retry_s / dt))
        self._max = max(1, math.ceil(max_interval_s / dt))
        self._give_up = max(1, math.ceil(give_up_s / dt))
        self._reack = max(1, math.ceil(reack_s / dt))  # kept for the mission field; see docs
        self.copy_interval = max(1, math.ceil(copy_interval_s / dt))
        self._pending: dict[tuple[int, int, int], _Pending] = {}
        self._seen: dict[tuple[int, int, int], int] = {}  # key -> tick of my last ack
        self._acks: list[tuple[int, int, int]] = []
        self._watermark: dict[int, int] = {}  # issuer -> every seq up to it held
        self._above: dict[int, set[int]] = {}  # issuer -> seqs held above the watermark
        self._reacks: set[tuple[int, int, int]] = set()
        # (holder, issuer) -> [watermark, seqs held above it, tick of the last ack heard]
        self._heard: dict[tuple[int, int], list] = {}
        self._relays: list[tuple[int, int, int, int]] = []  # holder, issuer, kind|flags, seq
        self.estimator = LatencyEstimator(miss=lead_miss, per=lead_miss_per)
        self.overheard: list[Report] = []  # reports to another decision maker, heard anyway
        self._overheard: set[tuple[int, int]] = set()
        self.counters = ChannelCounters()
        self.seq = 0

    def __deepcopy__(self, memo) -> ReliableChannel:
        """An exact copy (a speculative batch's checkpoint): the overheard acks, one small
        list per (holder, issuer), copied directly (generic deep copy is most of the cost)."""
        import copy

        new = ReliableChannel.__new__(ReliableChannel)
        memo[id(self)] = new
        memo.setdefault(id(self.team), self.team)  # a frozenset of ints: a value
        d = dict(self.__dict__)
        heard = d.pop("_heard")
        new.__dict__.update(copy.deepcopy(d, memo))
        new._heard = {key: [h[0], set(h[1]), h[2]] for key, h in heard.items()}
        return new

    def rejoin(self, vid: int, tick: int) -> None:
        """``vid`` is heard again (present after an outage): repair goes to it again, first of
        my decisions it missed while it was away (parked), from this tick on."""
        if vid == self.me or vid not in self.team or vid in self.members:
            return
        self.members.add(vid)
        for msg in self._parked.pop(vid, []):
            key = (KIND_DECISION, msg.issuer, msg.seq)
            p = self._pending.get(key)
            if p is not None:
                p.waiting.add(vid)
                p.next_tick = min(p.next_tick, tick)
                continue
            rto = self._rto()
            self._pending[key] = _Pending(
                msg, KIND_DECISION, {vid}, [], tick, rto, tick + self._give_up, []
            )

    def _park(self, vid: int, msg: Decision) -> None:
        """A decision ``vid`` has not acknowledged while it is not a member (lost)."""
        parked = self._parked.setdefault(vid, [])
        if msg not in parked:
            parked.append(msg)

    def next_seq(self) -> int:
        self.seq = (self.seq + 1) & 0xFFFF
        return self.seq

    def lead_ticks(self, lead_max: int) -> int:
        """The lead of an automatic-lead decision issued now (see :class:`LatencyEstimator`)."""
        self.estimator.lead_max = lead_max
        return self.estimator.lead(self.copy_interval, lead_max, len(self.members))

    # ---------------------------------------------------------------- sending
    def send(
        self,
        msg: Decision | Report,
        tick: int,
        to: set[int] | None = None,
        due: int | None = None,
    ) -> bytes:
        """Broadcast ``msg`` and repair it until ``to`` (default: all) acknowledge.

        ``due``: the tick by which receivers should hold it (a decision's stamp ahead).
        """
        data = self.codec.encode(msg)
        kind = KIND_DECISION if isinstance(msg, Decision) else KIND_REPORT
        waiting = (set(to) if to is not None else set(self.members)) & self.members
        if kind == KIND_DECISION and to is None:
            for vid in sorted(self.team - self.members):
                self._park(vid, msg)
        self.ep.publish(data, tick)
        if waiting:
            early, blind_only = self._early_schedule(tick, due, waiting)
            rto = self._rto()
            self._pending[(kind, msg.issuer, msg.seq)] = _Pending(
                msg,
                kind,
                waiting,
                [tick],
                early[0] if early else tick + rto,
                rto,
                tick + self._give_up,
                early,
                blind_only=blind_only,
            )
        return data

    def _early_schedule(
        self, tick: int, due: int | None, waiting: set[int]
    ) -> tuple[list[int], set[int]]:
        """Ticks of the early copies of a message due at ``due``: ``copies() - 1`` of them,
        evenly spread (at least ``copy_interval`` apart) over the window in which a copy can
        still arrive by ``due`` (send tick + measured one-way latency <= due); and the ticks of
        those sent only if the link is still blind when they are due.

        With ``per="blind"`` and no latency measured, the posterior mean's copies leave in the
        first half of the lead (as ``"receiver"``) and the predictive's further ones in its
        second third (a copy there still arrives by the stamp over a link up to a third of the
        lead long), each only if the link is still blind when it is due: on a short link the
        first acks are back by then, the latency is known, and those copies are not sent."""
        if due is None:
            return [], set()
        est = self.estimator
        d = est.one_way
        # latency not measured yet: assume it may take up to half the lead
        window = (due - tick) // 2 if d is None else due - d - tick
        if d is None and est.per == "blind":
            lead = due - tick
            first = self._spread(tick, window, est.mean_copies() - 1)
            extra = est.predictive_copies(len(waiting)) - 1 - len(first)
            rest = [t for t in self._spread(tick + lead // 3, lead // 3, extra) if t not in first]
            return sorted(first + rest), set(rest)
        sched = self._spread(tick, window, est.copies(len(waiting)) - 1)
        if sched and d is not None and est.per == "decision":
            # half a round trip apart where the window allows: copy j + 2 then leaves after the
            # acks of copy j are back, addressed only to the vehicles that have not acknowledged
            gap = min(max(self.copy_interval, d + 1), sched[0] - tick)
            sched = [tick + gap * (j + 1) for j in range(len(sched))]
        return sched, set()

    def _spread(self, start: int, window: int, n: int) -> list[int]:
        """``n`` ticks evenly spread over ``(start, start + window]``, at least
        ``copy_interval`` apart (fewer if the window is short)."""
        n = min(n, window // self.copy_interval)
        if n <= 0:
            return []
        gap = window // n
        return [start + gap * (j + 1) for j in range(n)]

    def send_copy(self, msg: Decision, tick: int, to: set[int]) -> None:
        """One copy of ``msg`` (any issuer's) addressed to ``to``: the answer to a log request."""
        self.ep.publish(self.codec.encode(Repair(tuple(sorted(to)), tick, msg)), tick)

    def send_unreliable(self, msg: Checksum, tick: int) -> None:
        self.ep.publish(self.codec.encode(msg), tick)

    def _rto(self) -> int:
        d = self.estimator.one_way
        return self._first if d is None else 2 * d + 2

    def service(self, tick: int) -> None:
        """Send the acks of this tick (one ack set) and the copies that are due (call once per
        tick, after :meth:`poll`)."""
        self._flush_acks(tick)
        for key in list(self._pending):
            p = self._pending[key]
            p.waiting &= self.members
            if not p.waiting:
                del self._pending[key]
                continue
            if tick >= p.deadline and not p.flagged:
                # past the history horizon: flag it, and keep repairing at the longest interval
                # (a receiver that gets it late rebuilds its replica: catch-up)
                self.counters.give_ups += 1
                p.flagged = True
            if tick < p.next_tick:
                continue
            if p.early and tick >= p.early[0] and p.early[0] in p.blind_only:
                if not self.estimator.blind:  # acks can inform the repair now: not needed
                    p.early = [t for t in p.early if t not in p.blind_only]
                    p.blind_only = set()
                    p.next_tick = (
                        p.early[0]
                        if p.early
                        else max(tick, p.copies[-1] + max(p.interval, self._rto()))
                    )
                    continue
            if p.early and tick >= p.early[0] and tick - p.copies[0] < self._rto():
                # no ack can be back yet: every addressee still waits and none can be asked to
                # ack again, so the copy need not name them (the message itself, 7 B less)
                self.ep.publish(self.codec.encode(p.msg), tick)
            else:
                rep = Repair(tuple(sorted(p.waiting)), tick, p.msg)
                self.ep.publish(self.codec.encode(rep), tick)
            p.copies.append(tick)
            if p.early and tick >= p.early[0]:
                p.early.pop(0)
                self.counters.early_copies += 1
            else:
                self.counters.retransmissions += 1
                p.interval = min(2 * p.interval, self._max)
            # next: an early copy if one is left, else a timeout after the last copy
            p.next_tick = p.early[0] if p.early else tick + max(p.interval, self._rto())

    def settle(self, kind: int, seq: int) -> None:
        """My message ``(kind, seq)`` was answered (a decision that acts on a report): it is
        acknowledged implicitly, stop repairing it."""
        self._pending.pop((kind, self.me, seq), None)

    def answer(self, kind: int, issuer: int, seq: int) -> None:
        """I answer message ``(kind, issuer, seq)`` with a decision: it carries the ack."""
        key = (kind, issuer, seq)
        if key in self._acks:
            self._acks.remove(key)

    @property
    def unacknowledged(self) -> int:
        return len(self._pending)

    # ---------------------------------------------------------------- receiving
    def poll(self, tick: int, accept_reports: bool = True) -> tuple[list, list[Presence]]:
        """Messages that arrived by ``tick`` (each delivered once) and presence changes;
        the acks they call for leave in one ack set at the next :meth:`service`."""
        presence = self.ep.presence(tick)
        for ev in presence:
            if ev.vehicle == self.me:
                continue  # my own link (an outage): local knowledge, no membership change
            if not ev.alive and ev.vehicle in self.members:
                for p in self._pending.values():
                    if ev.vehicle in p.waiting and p.kind == KIND_DECISION:
                        self._park(ev.vehicle, p.msg)
                self.members.discard(ev.vehicle)
                self.counters.lost_peers.append(ev.vehicle)
            elif ev.alive:
                self.rejoin(ev.vehicle, tick)
        out = []
        for _src, data in self.ep.receive(tick):
            try:
                msg = self.codec.decode(data)
            except AuthenticationError:
                self.counters.rejected_forged += 1
                continue
            except MessageError:
                self.counters.rejected_malformed += 1
                continue
            if isinstance(msg, AckSet):
                self._on_acks(msg, tick)
                continue
            if isinstance(msg, Ack):
                p = self._pending.get((msg.kind, msg.issuer, msg.seq))
                if p is not None and msg.sender != self.me:
                    p.waiting.discard(msg.sender)
                continue
            if isinstance(msg, Checksum):
                out.append(msg)
                continue
            copy_tick = None
            if isinstance(msg, Repair):
                if self.me not in msg.to:
                    self._hold(msg.inner.issuer, msg.inner.seq)
                    self._relay(msg, tick)
                    continue  # a copy for the vehicles that have not acknowledged
                copy_tick = unwrap16(msg.tick, tick)
                self.estimator.add_latency(tick - copy_tick)
                msg = msg.inner
            if msg.issuer == self.me:
                continue
            kind = KIND_DECISION if isinstance(msg, Decision) else KIND_REPORT
            self._hold(msg.issuer, msg.seq)
            if kind == KIND_REPORT and (msg.vehicles and self.me not in msg.vehicles):
                if msg.key not in self._overheard:  # addressed to another decision maker
                    self._overheard.add(msg.key)
                    self.overheard.append(msg)
                continue
            key = (kind, msg.issuer, msg.seq)
            last = self._seen.get(key)
            if last is None:
                if kind == KIND_REPORT and copy_tick is None:
                    self.estimator.add_latency(tick - msg.tick)  # a report's first copy
                out.append(msg)
                self._ack(key, tick)
            else:
                self.counters.duplicates += 1
                if copy_tick is not None and copy_tick - last >= tick - copy_tick:
                    self._ack(key, tick, again=True)  # sent after my ack should have come
        return out, presence

    def _on_acks(self, msg: AckSet, tick: int) -> None:
        if msg.sender == self.me:
            return
        sent = unwrap16(msg.tick, tick)
        self.estimator.add_latency(tick - sent)
        holder = msg.sender
        for issuer, flagged, seq in msg.entries:
            if flagged == RELAY:
                holder = issuer  # the entries that follow are acks heard from this vehicle
                continue
            if holder == self.me:
                continue
            if holder == msg.sender:
                self._heard_ack(holder, issuer, flagged, seq, sent)
            if issuer != self.me:
                continue
            if flagged & CUMULATIVE:
                for key, q in self._pending.items():
                    if key[2] < seq and holder not in q.acked:
                        q.acked.add(holder)  # held: its own ack was lost
                        q.waiting.discard(holder)
            p = self._pending.get((flagged & ~(REACK | CUMULATIVE), issuer, seq))
            if p is None or holder in p.acked:
                continue
            p.acked.add(holder)
            p.waiting.discard(holder)
            if flagged & REACK or holder != msg.sender:
                continue  # the receiver held it earlier: says nothing about the copies' fate
            could = [s for s in p.copies if s + self.estimator.min_latency <= sent]
            if could:
                self.estimator.add_outcome(len(could) - 1, len(could))

    def _heard_ack(self, holder: int, issuer: int, flagged: int, seq: int, sent: int) -> None:
        """``holder`` acknowledged ``(issuer, seq)`` in an ack set I overheard (sent at ``sent``)."""
        h = self._heard.setdefault((holder, issuer), [0, set(), sent])
        if flagged & CUMULATIVE:
            h[0] = max(h[0], seq)
        else:
            h[1].add(seq)
        h[2] = max(h[2], sent)

    def _relay(self, rep: Repair, tick: int) -> None:
        """A copy not addressed to me: if I heard one of its addressees acknowledge it before
        the copy left (copy tick - ack tick >= the copy's latency: its ack was lost on the way
        to the issuer), relay that ack in my next ack set (one of :data:`RELAYERS` vehicles)."""
        inner = rep.inner
        copy_tick = unwrap16(rep.tick, tick)
        others = sorted((self.members | {self.me}) - set(rep.to) - {inner.issuer})
        if self.me not in others[:RELAYERS]:
            return
        kind = KIND_DECISION if isinstance(inner, Decision) else KIND_REPORT
        for h in rep.to:
            heard = self._heard.get((h, inner.issuer))
            if heard is None or copy_tick - heard[2] < tick - copy_tick:
                continue
            if inner.seq <= heard[0]:
                flagged = kind | CUMULATIVE
            elif inner.seq in heard[1]:
                flagged = kind
            else:
                continue
            key = (h, inner.issuer, flagged, inner.seq)
            if key not in self._relays:  # again for every such copy: the relay was lost too
                self._relays.append(key)

    def _hold(self, issuer: int, seq: int) -> None:
        """Record that I hold message ``seq`` of ``issuer`` (for the cumulative flag)."""
        w = self._watermark.get(issuer, 0)
        if seq <= w:
            return
        above = self._above.setdefault(issuer, set())
        above.add(seq)
        while w + 1 in above:
            w += 1
            above.discard(w)
        self._watermark[issuer] = w

    def _ack(self, key: tuple[int, int, int], tick: int, again: bool = False) -> None:
        if key not in self._acks:
            self._acks.append(key)
        if again:
            self._reacks.add(key)
        self._seen[key] = tick

    def _flush_acks(self, tick: int) -> None:
        if not self._acks and not self._relays:
            return
        entries = tuple(
            (
                issuer,
                kind
                | (REACK if (kind, issuer, seq) in self._reacks else 0)
                | (CUMULATIVE if seq <= self._watermark.get(issuer, 0) else 0),
                seq,
            )
            for kind, issuer, seq in self._acks[:255]
        )
        self._acks = self._acks[255:]
        relayed: list[tuple[int, int, int]] = []
        for holder in sorted({r[0] for r in self._relays}):
            relayed.append((holder, RELAY, 0))
            relayed += [(i, f, q) for h, i, f, q in self._relays if h == holder]
        self._relays = []
        entries = (entries + tuple(relayed))[:255]
        self._reacks.clear()
        self.ep.publish(self.codec.encode(AckSet(self.me, tick, entries)), tick)
        self.counters.acks_sent += 1
        if self._acks:
            self._flush_acks(tick)


__all__ = ["CUMULATIVE", "REACK", "RELAY", "ChannelCounters", "LatencyEstimator", "ReliableChannel"]
