"""In-process transport: every vehicle in one process, the link model at each receiver.

Messages published at tick ``k`` are queued at every other live endpoint with the arrival tick
drawn by :class:`refswarm.comms.link.LinkModel` for that directed link (or dropped).  Presence changes
(a vehicle closes its endpoint) reach the others after the link's base delay, as a liveliness
token would; an outage's lost and back changes are scheduled when an endpoint opens.  ``inject`` lets a test play an outsider that is not a team member (forged or
malformed traffic); injected bytes are not team traffic and are not counted.
"""

from __future__ import annotations

import heapq
import math

from refswarm.comms.link import LinkModel
from refswarm.comms.transport import Presence, TrafficStats, pop_due


class InProcEndpoint:
    """One vehicle's attachment to the in-process bus."""

    def __init__(self, bus: InProcTransport, vehicle_id: int) -> None:
        self.bus = bus
        self.vehicle_id = int(vehicle_id)
        self._queue: list[tuple[int, int, int, bytes]] = []
        self._presence: list[tuple[int, int, Presence]] = []
        self.closed = False

    def publish(self, data: bytes, tick: int) -> None:
        if self.closed:
            return
        self.bus._publish(self.vehicle_id, bytes(data), tick)

    def receive(self, tick: int) -> list[tuple[int, bytes]]:
        return [(src, data) for _, _, src, data in pop_due(self._queue, tick)]

    def presence(self, tick: int) -> list[Presence]:
        return [item[2] for item in pop_due(self._presence, tick)]

    def close(self, tick: int) -> None:
        if not self.closed:
            self.closed = True
            self.bus._leave(self.vehicle_id, tick)


class InProcTransport:
    """The bus: endpoints by id, one :class:`LinkModel`, traffic counters."""

    def __init__(self, links: LinkModel) -> None:
        self.links = links
        self.endpoints: dict[int, InProcEndpoint] = {}
        self.stats = TrafficStats()
        self._order = 0

    def open_endpoint(self, vehicle_id: int) -> InProcEndpoint:
        ep = InProcEndpoint(self, vehicle_id)
        self.endpoints[int(vehicle_id)] = ep
        for change in self.links.presence_changes(int(vehicle_id)):  # outages (link.py)
            self._order += 1
            heapq.heappush(ep._presence, (change.tick, self._order, change))
        return ep

    def _push(self, ep: InProcEndpoint, arrival: int, src: int, data: bytes) -> None:
        self._order += 1
        heapq.heappush(ep._queue, (arrival, self._order, src, data))

    def _publish(self, src: int, data: bytes, tick: int) -> None:
        self.stats.count(data)
        for dst in sorted(self.endpoints):
            ep = self.endpoints[dst]
            if dst == src or ep.closed:
                continue
            arrival = self.links.arrival(src, dst, tick)
            if arrival is not None:
                self._push(ep, arrival, src, data)

    def _leave(self, vid: int, tick: int) -> None:
        for dst in sorted(self.endpoints):
            ep = self.endpoints[dst]
            if dst == vid or ep.closed:
                continue
            delay = self.links.link(vid, dst).params.delay_s
            arrival = tick + max(1, math.ceil(delay / self.links.dt - 1e-9))
            self._order += 1
            heapq.heappush(ep._presence, (arrival, self._order, Presence(vid, False, arrival)))

    def inject(self, data: bytes, tick: int, src: int = 0) -> None:
        """Deliver raw bytes from a non-member to every endpoint at ``tick + 1`` (tests)."""
        for dst in sorted(self.endpoints):
            ep = self.endpoints[dst]
            if not ep.closed:
                self._push(ep, tick + 1, src, bytes(data))


__all__ = ["InProcEndpoint", "InProcTransport"]
