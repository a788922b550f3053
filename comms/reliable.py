"""Repair over a lossy link: acknowledgements plus re-broadcast with back-off (spec §4.7).

A reliable message (a global decision or a local report) is broadcast once, then re-broadcast
after 1 s, 2 s, 4 s, 4 s, ... until every addressee still present has acknowledged it, or the
give-up time (the replica history horizon, 30 s by default) has passed, which raises a
divergence flag.  A receiver acknowledges the first copy at once and a duplicate only if its
last acknowledgement of that message is at least ``reack_s`` old (its ack may have been
lost), so a long delay does not multiply acks.  Duplicates are harmless to the replica (the
log deduplicates on (issuer, sequence)); every copy and every ack is team traffic and is
counted by the transport.  The layer sits on any :class:`refswarm.comms.transport.Endpoint`, so the
Zenoh transport reuses it unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from refswarm.comms.messages import (
    KIND_DECISION,
    KIND_REPORT,
    Ack,
    AuthenticationError,
    Checksum,
    Codec,
    Decision,
    MessageError,
    Report,
)
from refswarm.comms.transport import Endpoint, Presence


@dataclass
class _Pending:
    data: bytes
    waiting: set[int]
    next_tick: int
    interval: int
    deadline: int


@dataclass
class ChannelCounters:
    """What the repair layer saw (rejections are per copy received)."""

    rejected_forged: int = 0
    rejected_malformed: int = 0
    rejected_replayed: int = 0  # counted by a transport that can tell (the Zenoh frame)
    duplicates: int = 0
    retransmissions: int = 0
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
    ) -> None:
        self.ep = endpoint
        self.codec = codec
        self.me = endpoint.vehicle_id
        self.members = set(members) - {self.me}
        self.dt = dt
        self._first = max(1, math.ceil(first_retry_s / dt))
        self._max = max(1, math.ceil(max_interval_s / dt))
        self._give_up = max(1, math.ceil(give_up_s / dt))
        self._reack = max(1, math.ceil(reack_s / dt))
        self._pending: dict[tuple[int, int, int], _Pending] = {}
        self._seen: dict[tuple[int, int, int], int] = {}  # key -> tick of my last ack
        self.counters = ChannelCounters()
        self.seq = 0

    def next_seq(self) -> int:
        self.seq = (self.seq + 1) & 0xFFFF
        return self.seq

    # ---------------------------------------------------------------- sending
    def send(self, msg: Decision | Report, tick: int, to: set[int] | None = None) -> bytes:
        """Broadcast ``msg`` and keep repairing it until ``to`` (default: all) acknowledge."""
        data = self.codec.encode(msg)
        kind = KIND_DECISION if isinstance(msg, Decision) else KIND_REPORT
        waiting = (set(to) if to is not None else set(self.members)) & self.members
        self.ep.publish(data, tick)
        if waiting:
            self._pending[(kind, msg.issuer, msg.seq)] = _Pending(
                data, waiting, tick + self._first, self._first, tick + self._give_up
            )
        return data

    def send_unreliable(self, msg: Checksum, tick: int) -> None:
        self.ep.publish(self.codec.encode(msg), tick)

    def service(self, tick: int) -> None:
        """Re-broadcast what is due (call once per tick, after :meth:`poll`)."""
        for key in list(self._pending):
            p = self._pending[key]
            p.waiting &= self.members
            if not p.waiting:
                del self._pending[key]
                continue
            if tick >= p.deadline:
                self.counters.give_ups += 1
                del self._pending[key]
                continue
            if tick >= p.next_tick:
                self.ep.publish(p.data, tick)
                self.counters.retransmissions += 1
                p.interval = min(2 * p.interval, self._max)
                p.next_tick = tick + p.interval

    @property
    def unacknowledged(self) -> int:
        return len(self._pending)

    # ---------------------------------------------------------------- receiving
    def poll(self, tick: int, accept_reports: bool = True) -> tuple[list, list[Presence]]:
        """Messages that arrived by ``tick`` (each delivered once) and presence changes."""
        presence = self.ep.presence(tick)
        for ev in presence:
            if not ev.alive and ev.vehicle in self.members:
                self.members.discard(ev.vehicle)
                self.counters.lost_peers.append(ev.vehicle)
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
            if isinstance(msg, Ack):
                if msg.sender == self.me:
                    continue
                p = self._pending.get((msg.kind, msg.issuer, msg.seq))
                if p is not None:
                    p.waiting.discard(msg.sender)
                continue
            if isinstance(msg, Checksum):
                out.append(msg)
                continue
            if msg.issuer == self.me:
                continue
            kind = KIND_DECISION if isinstance(msg, Decision) else KIND_REPORT
            if kind == KIND_REPORT and (msg.vehicles and self.me not in msg.vehicles):
                continue  # a report addressed to another decision maker
            key = (kind, msg.issuer, msg.seq)
            last = self._seen.get(key)
            if last is None:
                out.append(msg)
                self._ack(key, tick)
            else:
                self.counters.duplicates += 1
                if tick - last >= self._reack:
                    self._ack(key, tick)
        return out, presence

    def _ack(self, key: tuple[int, int, int], tick: int) -> None:
        kind, issuer, seq = key
        self.ep.publish(self.codec.encode(Ack(self.me, issuer, kind, seq)), tick)
        self._seen[key] = tick
        self.counters.acks_sent += 1


__all__ = ["ChannelCounters", "ReliableChannel"]
