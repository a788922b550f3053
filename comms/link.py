"""Link impairment applied at the receiving end, in simulated time (DESIGN.md, docs/ch10-cooperative.md §4.7).

Each directed link ``(src, dst)`` has a fixed delay, a jitter (uniform in ``[0, jitter]``
added to the delay) and a loss process:

* ``bernoulli``: independent drops with probability ``p``;
* ``gilbert``: Gilbert-Elliott stepped *per message* (a two-state Markov chain Good/Bad with
  transition probabilities ``p_gb``, ``p_bg`` per message and per-state drop probabilities);
* ``gilbert_time``: Gilbert-Elliott in *simulated time*: the link alternates Good and Bad
  periods of exponential length with means ``gap_s`` and ``burst_s`` seconds, whatever the
  traffic, so a burst swallows every copy sent during it (docs/reliable-delivery.md).

A partition schedule (:class:`Cut`) drops every message sent on a cut link during its window.
An :class:`Outage` is one vehicle's link down: nothing it sends or is sent during the window
arrives, and, unlike a partition, its liveliness lapses: its teammates see it lost ``lease_s``
after the outage starts and present again when it ends (:meth:`LinkModel.presence_changes`).
Every draw comes from a generator seeded by ``(mission seed, src, dst, n)`` where ``n`` counts
the messages seen on that link (the time-based chain by ``(seed, src, dst, period)``), so the
outcome depends only on the mission seed and the message order on the link.

A message sent at tick ``k`` arrives at ``k + max(1, ceil(delay / dt))``: at least one tick, so
delivery never depends on the order in which vehicles are stepped within a tick.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from refswarm.comms.transport import Presence


@dataclass(frozen=True)
class LossModel:
    """``kind`` "none", "bernoulli" (``p``), "gilbert" (``p_gb``, ``p_bg``, ``loss_good``,
    ``loss_bad``) or "gilbert_time" (``loss_good``, ``loss_bad``, ``burst_s``, ``gap_s``)."""

    kind: str = "none"
    p: float = 0.0
    p_gb: float = 0.0
    p_bg: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0
    burst_s: float = 1.0
    gap_s: float = 10.0

    def __post_init__(self) -> None:
        if self.kind not in ("none", "bernoulli", "gilbert", "gilbert_time"):
            raise ValueError(f"unknown loss model {self.kind!r}")
        for name in ("p", "p_gb", "p_bg", "loss_good", "loss_bad"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"loss {name} must be in [0, 1], got {v}")
        if not (self.burst_s > 0 and self.gap_s > 0):
            raise ValueError("burst_s and gap_s must be positive")

    @property
    def mean_loss(self) -> float:
        """Long-run drop probability."""
        if self.kind == "bernoulli":
            return self.p
        if self.kind == "gilbert":
            tot = self.p_gb + self.p_bg
            pi_bad = self.p_gb / tot if tot > 0 else 0.0
            return (1 - pi_bad) * self.loss_good + pi_bad * self.loss_bad
        if self.kind == "gilbert_time":
            pi_bad = self.burst_s / (self.burst_s + self.gap_s)
            return (1 - pi_bad) * self.loss_good + pi_bad * self.loss_bad
        return 0.0


def parse_loss(text: str) -> LossModel:
    """The ``--loss`` syntax (docs/reliable-delivery.md):

    * ``P``: Bernoulli loss with probability P (``0`` is no loss);
    * ``ge:GOOD,BAD,BURST,GAP``: Gilbert-Elliott in simulated time, drop probability GOOD in
      the Good state and BAD in bursts, mean burst and gap durations in seconds (a trailing
      ``s`` is allowed), e.g. ``ge:0.05,0.9,2s,10s``;
    * ``gm:P_GB,P_BG,GOOD,BAD``: Gilbert-Elliott stepped per message.

    Raises ValueError with a one-line reason.
    """
    text = text.strip()
    head, _, rest = text.partition(":")
    try:
        if not rest:
            p = float(text)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"loss probability must be in [0, 1], got {p}")
            return LossModel("bernoulli", p=p) if p > 0 else LossModel()
        parts = [x.strip() for x in rest.split(",")]
        if head == "ge" and len(parts) == 4:
            g, b, burst, gap = parts
            return LossModel(
                "gilbert_time",
                loss_good=float(g),
                loss_bad=float(b),
                burst_s=float(burst.removesuffix("s")),
                gap_s=float(gap.removesuffix("s")),
            )
        if head == "gm" and len(parts) == 4:
            a, b, g, bad = (float(x) for x in parts)
            return LossModel("gilbert", p_gb=a, p_bg=b, loss_good=g, loss_bad=bad)
    except ValueError as exc:
        raise ValueError(f"bad loss {text!r}: {exc}") from None
    raise ValueError(
        f"bad loss {text!r}: use P, ge:GOOD,BAD,BURST_S,GAP_S or gm:P_GB,P_BG,GOOD,BAD"
    )


@dataclass(frozen=True)
class Cut:
    """A partition: from ``t0_s`` to ``t1_s`` nothing sent by a vehicle of ``a`` reaches one of
    ``b`` (and, unless ``one_way``, nothing from ``b`` reaches ``a``)."""

    t0_s: float
    t1_s: float
    a: frozenset[int]
    b: frozenset[int]
    one_way: bool = False

    def cuts(self, src: int, dst: int, t: float) -> bool:
        if not self.t0_s <= t < self.t1_s:
            return False
        if src in self.a and dst in self.b:
            return True
        return not self.one_way and src in self.b and dst in self.a


@dataclass(frozen=True)
class Outage:
    """Vehicle ``vehicle`` has no link from ``t0_s`` to ``t1_s`` (its radio or session is down)."""

    vehicle: int
    t0_s: float
    t1_s: float

    def cuts(self, src: int, dst: int, t: float) -> bool:
        return self.t0_s <= t < self.t1_s and self.vehicle in (src, dst)


@dataclass(frozen=True)
class LinkParameters:
    """Delay (s), jitter (s) and loss of one directed link."""

    delay_s: float = 0.0
    jitter_s: float = 0.0
    loss: LossModel = LossModel()

    def __post_init__(self) -> None:
        if self.delay_s < 0 or self.jitter_s < 0:
            raise ValueError("delay and jitter must be non-negative")


class LinkState:
    """The random state of one directed link (message counter, Gilbert-Elliott state)."""

    def __init__(self, params: LinkParameters, seed: int, src: int, dst: int, dt: float) -> None:
        self.params = params
        self.seed = int(seed)
        self.src, self.dst = int(src), int(dst)
        self.dt = dt
        self.count = 0
        self.bad = False
        self.dropped = 0
        self.delivered = 0
        self.cuts: tuple[Cut, ...] = ()
        self._periods: list[float] = []  # ends of alternating Good, Bad, Good, ... periods (s)

    def bad_at(self, t: float) -> bool:
        """Time-based Gilbert-Elliott state at ``t`` s (the chain starts Good at 0)."""
        loss = self.params.loss
        ends = self._periods
        while not ends or ends[-1] <= t:
            j = len(ends)
            rng = np.random.default_rng([self.seed, self.src, self.dst, 0x6E, j])
            mean = loss.gap_s if j % 2 == 0 else loss.burst_s
            ends.append((ends[-1] if ends else 0.0) + float(rng.exponential(mean)))
        return bisect.bisect_right(ends, t) % 2 == 1

    def arrival(self, send_tick: int) -> int | None:
        """Arrival tick of the next message on this link, or None if it is lost."""
        p = self.params
        rng = np.random.default_rng([self.seed, self.src, self.dst, self.count])
        self.count += 1
        u_state, u_loss, u_jit = rng.random(3)
        loss = p.loss
        t = send_tick * self.dt
        if any(c.cuts(self.src, self.dst, t) for c in self.cuts):
            self.dropped += 1
            return None
        if loss.kind == "gilbert_time":
            self.bad = self.bad_at(t)
            drop = u_loss < (loss.loss_bad if self.bad else loss.loss_good)
        elif loss.kind == "gilbert":
            self.bad = (u_state >= loss.p_bg) if self.bad else (u_state < loss.p_gb)
            drop = u_loss < (loss.loss_bad if self.bad else loss.loss_good)
        elif loss.kind == "bernoulli":
            drop = u_loss < loss.p
        else:
            drop = False
        if drop:
            self.dropped += 1
            return None
        self.delivered += 1
        delay = p.delay_s + p.jitter_s * u_jit
        return send_tick + max(1, math.ceil(delay / self.dt - 1e-9))


class LinkModel:
    """Per-link parameters: a default plus overrides for given ``(src, dst)`` pairs."""

    def __init__(
        self,
        default: LinkParameters,
        seed: int,
        dt: float,
        overrides: dict[tuple[int, int], LinkParameters] | None = None,
        cuts: tuple[Cut, ...] = (),
        outages: tuple[Outage, ...] = (),
        lease_s: float = 2.0,
    ) -> None:
        self.default = default
        self.seed = seed
        self.dt = dt
        self.overrides = dict(overrides or {})
        self.outages = tuple(outages)
        self.lease_s = float(lease_s)
        self.cuts = tuple(cuts) + self.outages
        self._links: dict[tuple[int, int], LinkState] = {}

    def link(self, src: int, dst: int) -> LinkState:
        key = (src, dst)
        st = self._links.get(key)
        if st is None:
            st = LinkState(self.overrides.get(key, self.default), self.seed, src, dst, self.dt)
            st.cuts = self.cuts
            self._links[key] = st
        return st

    def arrival(self, src: int, dst: int, send_tick: int) -> int | None:
        return self.link(src, dst).arrival(send_tick)

    def presence_changes(self, me: int) -> list[Presence]:
        """The presence changes the outages cause at vehicle ``me``, in tick order.

        A teammate ``v`` whose outage outlasts the lease is seen lost at ``t0 + lease`` and
        alive again at ``t1 +`` the base delay of the link ``v -> me`` (its liveliness token
        comes back with its first message).  ``me``'s own outage is local knowledge (its radio
        or session is down): ``Presence(me, False)`` at ``t0``, ``Presence(me, True)`` at ``t1``.
        A shorter outage changes nobody's presence (repair covers it).
        """
        out = []
        tick = self._tick
        for o in self.outages:
            if o.vehicle == me:
                out += [Presence(me, False, tick(o.t0_s)), Presence(me, True, tick(o.t1_s))]
            elif o.t1_s - o.t0_s > self.lease_s:
                back = tick(o.t1_s) + max(
                    1, math.ceil(self.link(o.vehicle, me).params.delay_s / self.dt - 1e-9)
                )
                lost = tick(o.t0_s + self.lease_s)
                out += [Presence(o.vehicle, False, lost), Presence(o.vehicle, True, back)]
        return sorted(out, key=lambda p: (p.tick, p.vehicle, p.alive))

    def _tick(self, t: float) -> int:
        return int(round(t / self.dt))

    @property
    def dropped(self) -> int:
        return sum(s.dropped for s in self._links.values())


__all__ = ["Cut", "LinkModel", "Outage", "LinkParameters", "LinkState", "LossModel", "parse_loss"]
