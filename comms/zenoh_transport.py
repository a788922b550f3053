"""The team link over Eclipse Zenoh: the :class:`refswarm.comms.transport.Endpoint` of a vehicle process.

A vehicle publishes its team messages on ``refswarm/<run>/team/<id>`` and subscribes to
``team/**``.  The bytes handed to Zenoh are the message itself (``comm_bytes``, exactly what the
in-process transport counts) and an authenticated *frame* in the Zenoh attachment:

    sender 1 | counter 4 | send tick 4 | send time 8 (float64, CLOCK_MONOTONIC) | tag 8

``counter`` numbers the sender's publications (1, 2, ...); the tag is HMAC-SHA256 (truncated
to 8 bytes) over frame and message with a key derived from the run's secret key.  The frame is
what makes the receiving end work like the in-process one:

* the link impairment (:class:`refswarm.comms.link.LinkModel`: delay, jitter, Bernoulli or
  Gilbert-Elliott loss, per directed link, seeded) is drawn at the receiver, in the sender's
  publication order, from the *send tick*: arrival tick ``= send + max(1, ceil(delay/dt))``,
  or dropped.  The draws on link ``(a, b)`` are the same as in-process because both count
  the messages ``a`` published while ``b`` listens;
* messages due at the same tick are handed over in the in-process order
  ``(arrival, send tick, sender, counter)``;
* in lockstep, the launcher's clock tells every receiver how many messages each sender
  published before the batch; :meth:`ZenohEndpoint.wait_for` waits for them, so a result
  never depends on delivery timing (the batch is never longer than the shortest link delay,
  so nothing sent inside a batch is due inside it);
* in real time an arrival that the physical link made later than the drawn one is
  delivered at the next tick (link delay is then real waiting plus the emulated one);
* a frame that does not parse (``rejected_malformed``), whose tag or sender is wrong
  (``rejected_forged``) or whose counter is not new (``rejected_replayed``: a recorded sample
  sent again) is dropped before the link model and counted.  The message's own tag
  (:class:`refswarm.comms.messages.Codec`) is checked again by the repair layer.

The send time is for the latency figures only (meaningful on one machine).
"""

from __future__ import annotations

import hashlib
import heapq
import hmac
import math
import struct
import threading
import time
from dataclasses import dataclass, field

from refswarm.comms.link import LinkModel
from refswarm.comms.transport import Presence, TrafficStats, pop_due
from refswarm.comms.zenoh_session import ZenohBus

FRAME = struct.Struct("<BIId")
FRAME_TAG_BYTES = 8
FRAME_BYTES = FRAME.size + FRAME_TAG_BYTES


def frame_key(key: bytes) -> bytes:
    """The frame-authentication key derived from the run's secret key."""
    return hashlib.sha256(b"refswarm-frame|" + key).digest()


def _tag(fkey: bytes, head: bytes, data: bytes) -> bytes:
    return hmac.new(fkey, head + data, hashlib.sha256).digest()[:FRAME_TAG_BYTES]


def make_frame(fkey: bytes, sender: int, counter: int, tick: int, data: bytes) -> bytes:
    head = FRAME.pack(sender, counter, tick, time.monotonic())
    return head + _tag(fkey, head, data)


@dataclass
class EndpointCounters:
    """What this receiving end rejected or saw (per copy received)."""

    rejected_forged: int = 0
    rejected_malformed: int = 0
    rejected_replayed: int = 0
    received: int = 0
    dropped_by_link: int = 0
    late_in_lockstep: int = 0
    wait_timeouts: int = 0
    frame_bytes: int = 0  # attachment bytes this vehicle handed to Zenoh
    latencies_s: dict[str, list[float]] = field(default_factory=dict)  # by message kind


class ZenohEndpoint:
    """One vehicle's attachment to the team over Zenoh (same interface as the in-process one)."""

    def __init__(
        self,
        bus: ZenohBus,
        vehicle_id: int,
        key: bytes,
        links: LinkModel | None = None,
        *,
        realtime: bool = False,
    ) -> None:
        self.bus = bus
        self.vehicle_id = int(vehicle_id)
        self.links = links
        self.realtime = realtime
        self.stats = TrafficStats()
        self.counters = EndpointCounters()
        self._fkey = frame_key(key)
        self._lock = threading.Lock()
        self._raw: list = []
        self._event = threading.Event()
        self._queue: list[tuple[int, int, int, int, bytes]] = []
        self._presence: list[tuple[int, int, Presence]] = []
        self._last: dict[int, int] = {}  # sender -> last counter accepted
        self._lost: set[int] = set()
        self.counter = 0
        self.now = 0
        self.closed = False
        self.left_at: int | None = None
        self.speculative = False
        self._held: list[tuple[int, int, bytes]] = []
        self._pub_key = f"team/{self.vehicle_id}"
        self._prefix = bus.key("team/")
        self._outages_scheduled = False
        self._schedule_outages()
        bus.listen(bus.key("team/**"), self._on_sample)

    def attach_links(self, links: LinkModel) -> None:
        self.links = links
        self._schedule_outages()

    def _schedule_outages(self) -> None:
        """The presence changes of the link model's outages (as in the in-process transport)."""
        if self.links is None or self._outages_scheduled:
            return
        self._outages_scheduled = True
        for j, change in enumerate(self.links.presence_changes(self.vehicle_id)):
            heapq.heappush(self._presence, (change.tick, -1 - j, change))

    # ------------------------------------------------------------------ Zenoh side
    def _on_sample(self, sample) -> None:
        att = sample.attachment
        item = (
            time.monotonic(),
            str(sample.key_expr),
            sample.payload.to_bytes(),
            None if att is None else att.to_bytes(),
        )
        with self._lock:
            self._raw.append(item)
        self._event.set()

    def _ingest(self) -> None:
        with self._lock:
            raw, self._raw = self._raw, []
            self._event.clear()
        c = self.counters
        for t_recv, key, data, att in raw:
            c.received += 1
            if att is None or len(att) != FRAME_BYTES:
                c.rejected_malformed += 1
                continue
            head, tag = att[: FRAME.size], att[FRAME.size :]
            sender, counter, tick, t_send = FRAME.unpack(head)
            if not hmac.compare_digest(tag, _tag(self._fkey, head, data)) or key != (
                self._prefix + str(sender)
            ):
                c.rejected_forged += 1
                continue
            if sender == self.vehicle_id:
                continue  # my own publication (delivered locally, or replayed by someone)
            if counter <= self._last.get(sender, 0):
                c.rejected_replayed += 1
                continue
            self._last[sender] = counter
            kind = chr(data[0]) if data else "?"
            c.latencies_s.setdefault(kind, []).append(t_recv - t_send)
            if self.closed:
                continue
            arrival = self.links.arrival(sender, self.vehicle_id, tick)
            if arrival is None:
                c.dropped_by_link += 1
                continue
            if arrival <= self.now:
                if not self.realtime:
                    c.late_in_lockstep += 1
                arrival = self.now + 1
            heapq.heappush(self._queue, (arrival, tick, sender, counter, data))

    # ------------------------------------------------------------------ Endpoint
    def publish(self, data: bytes, tick: int) -> None:
        if self.closed:
            return
        self.counter += 1
        data = bytes(data)
        self.stats.count(data)
        if self.speculative:
            self._held.append((self.counter, tick, data))
            return
        self._send(self.counter, tick, data)

    def _send(self, counter: int, tick: int, data: bytes) -> None:
        frame = make_frame(self._fkey, self.vehicle_id, counter, tick, data)
        self.counters.frame_bytes += len(frame)
        self.bus.put(self._pub_key, data, attachment=frame)

    # ------------------------------------------------------------------ speculation
    def first_held(self) -> int | None:
        """Send tick of the first publication held back in this speculative batch."""
        return self._held[0][1] if self._held else None

    def flush(self) -> None:
        """The speculative batch was committed: send what it published, in order."""
        held, self._held = self._held, []
        for counter, tick, data in held:
            self._send(counter, tick, data)

    #: The receiving and sending state a speculative batch may have to roll back.
    _SNAPSHOT_FIELDS = (
        "_queue",
        "_presence",
        "_lost",
        "counter",
        "now",
        "closed",
        "left_at",
        "stats",
        "links",
    )

    def snapshot(self) -> tuple:
        """The receiving and sending state (restored if a speculative batch is rolled back)."""
        import copy

        return copy.deepcopy(tuple(getattr(self, name) for name in self._SNAPSHOT_FIELDS))

    def restore(self, snap: tuple) -> None:
        import copy

        for name, value in zip(self._SNAPSHOT_FIELDS, copy.deepcopy(snap), strict=True):
            setattr(self, name, value)
        self._held = []

    def receive(self, tick: int) -> list[tuple[int, bytes]]:
        self.now = tick
        self._ingest()
        return [(src, data) for _, _, src, _, data in pop_due(self._queue, tick)]

    def presence(self, tick: int) -> list[Presence]:
        return [item[2] for item in pop_due(self._presence, tick)]

    def close(self, tick: int) -> None:
        """Leave the team at ``tick`` (a scheduled failure: the launcher announces it)."""
        if not self.closed:
            self.closed = True
            self.left_at = tick

    # ------------------------------------------------------------------ clock side
    def announce_lost(self, vid: int, tick: int) -> None:
        """``vid`` left at ``tick`` (from the launcher's clock): a presence change due after
        the link's base delay, as in the in-process transport."""
        if vid in self._lost or vid == self.vehicle_id:
            return
        self._lost.add(vid)
        delay = self.links.link(vid, self.vehicle_id).params.delay_s
        arrival = tick + max(1, math.ceil(delay / self.links.dt - 1e-9))
        if arrival <= self.now:
            arrival = self.now + 1
        heapq.heappush(self._presence, (arrival, vid, Presence(vid, False, arrival)))

    def wait_for(self, counts: dict[int, int], timeout: float = 5.0, stop=None) -> bool:
        """Block until every sender's first ``counts[sender]`` publications have arrived
        (False after ``timeout`` seconds, or at once when the event ``stop`` is set)."""
        end = time.monotonic() + timeout
        while True:
            if stop is not None and stop.is_set():
                return False
            self._ingest()
            missing = [
                s
                for s, n in counts.items()
                if s != self.vehicle_id and s not in self._lost and self._last.get(s, 0) < n
            ]
            if not missing:
                return True
            left = end - time.monotonic()
            if left <= 0:
                self.counters.wait_timeouts += 1
                return False
            self._event.wait(min(left, 0.05))


class ZenohTransport:
    """What :func:`refswarm.missions.build.build` needs: ``open_endpoint`` and ``stats``."""

    def __init__(self, bus: ZenohBus, key: bytes, *, realtime: bool = False) -> None:
        self.bus = bus
        self.key = key
        self.realtime = realtime
        self.links: LinkModel | None = None
        self.endpoints: dict[int, ZenohEndpoint] = {}
        self.stats = TrafficStats()

    def attach_links(self, links: LinkModel) -> None:
        self.links = links
        for ep in self.endpoints.values():
            ep.attach_links(links)

    def open_endpoint(self, vehicle_id: int) -> ZenohEndpoint:
        ep = ZenohEndpoint(self.bus, vehicle_id, self.key, self.links, realtime=self.realtime)
        self.endpoints[int(vehicle_id)] = ep
        self.stats = ep.stats
        return ep


__all__ = [
    "FRAME_BYTES",
    "EndpointCounters",
    "ZenohEndpoint",
    "ZenohTransport",
    "frame_key",
    "make_frame",
]
