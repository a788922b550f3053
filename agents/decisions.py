"""Decision making: timed and event rules, centralized (Master) or decentralized (§10.3).

Local intelligence produces *local events* (a target detected within the sensing radius of
the vehicle's actual position, an investigator reaching its target, a teammate lost).  The
decision maker turns events into global decisions:

* **centralized** (Master/Slave, §10.3.1): only the Master decides; a Slave relays its local
  events to the Master as reports (§10.2.1: this costs messages, §10.3.3).  If the Master is
  lost, authority passes to the lowest live id (a deterministic rule every vehicle applies
  to the same presence change); the successor also takes over the lost issuer's timed rules;
* **decentralized** (§10.3.3 variant): the vehicle that witnessed an event decides itself;
  reports of "target reached" go to the issuer of the investigation; a lost teammate is
  declared by the lowest-id vehicle still present.  Conflicts are resolved by the total
  order of the log and the tasks' guards (docs/ch10-cooperative.md §4.3 rule 7).

A vehicle declared lost that is heard again (its ``vehicle_back`` report, which carries its
actual state) is declared back by the same authority that declares losses: the Master, or
the lowest-id vehicle present other than the returner (docs/ch10-cooperative.md §1.8).

Decisions that consult the team ("the two closest to the target") read the issuer's
canonical replica at the stamp, so they are reproducible from the log (docs/ch10-cooperative.md §4.3 rule 2).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from refswarm.comms.messages import (
    EVENT_TARGET_DETECTED,
    EVENT_TARGET_REACHED,
    EVENT_VEHICLE_BACK,
    EVENT_VEHICLE_LOST,
    Decision,
)

#: ``lead_ticks`` of a rule whose lead is measured (``lead_s: auto``, see ``DecisionMaker.lead``).
AUTO_LEAD = -1

EVENTS = {
    "target_detected": EVENT_TARGET_DETECTED,
    "target_reached": EVENT_TARGET_REACHED,
    "vehicle_lost": EVENT_VEHICLE_LOST,
    "vehicle_back": EVENT_VEHICLE_BACK,
}


@dataclass(frozen=True)
class TimedRule:
    """Issue ``task`` at ``tick`` (by ``issuer``), stamped ``lead_ticks`` later (a lead time, so
    that most receivers have it before it is due), with an optional fixed payload."""

    tick: int
    task: int
    issuer: int
    vehicles: tuple[int, ...] = ()
    point: tuple[float, ...] | None = None
    ref: int = 0
    lead_ticks: int = 0


@dataclass(frozen=True)
class EventRule:
    """On ``event`` issue ``task``; ``select`` > 0 sends the ``select`` closest vehicles."""

    event: int
    task: int
    select: int = 0
    lead_ticks: int = 0


@dataclass(frozen=True)
class LocalEvent:
    """Something one vehicle witnessed (its local information, Fig. 10.1)."""

    event: int
    ref: int
    tick: int
    witness: int
    point: tuple[float, ...] | None = None


@dataclass
class DecisionMaker:
    """The decision logic of one vehicle (it may have no authority at all)."""

    me: int
    mode: str  # "centralized" or "decentralized"
    master: int
    timed: tuple[TimedRule, ...] = ()
    rules: tuple[EventRule, ...] = ()
    lost: set[int] = field(default_factory=set)
    lead_max: int = 0  # bound of automatic leads (ticks)
    _queue: list[LocalEvent] = field(default_factory=list)
    _requested: list[tuple] = field(default_factory=list)
    _done: set[tuple[int, int]] = field(default_factory=set)
    _reached: dict[int, set[int]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.mode not in ("centralized", "decentralized"):
            raise ValueError(f"decision mode must be centralized or decentralized, got {self.mode}")
        self.first_master = self.master

    def authority(self, issuer: int, ids) -> int:
        """Who issues what ``issuer`` would: itself, or the lowest live id once it is lost."""
        if issuer not in self.lost:
            return issuer
        live = [v for v in ids if v not in self.lost]
        return min(live) if live else self.me

    def lose(self, vid: int, ids) -> bool:
        """``vid`` was lost; returns True if it was the Master (authority moved on)."""
        self.lost.add(vid)
        if vid == self.master:
            self.master = self.authority(vid, ids)
            return True
        return False

    def restore(self, vid: int, ids) -> bool:
        """``vid`` was declared back (its decision is in my log); authority returns to the
        mission's Master if it is present again.  Returns True if the Master changed."""
        self.lost.discard(vid)
        master = self.authority(self.first_master, ids)
        changed, self.master = master != self.master, master
        return changed

    def rule_for(self, event: int) -> EventRule | None:
        for r in self.rules:
            if r.event == event:
                return r
        return None

    def addressee(self, ev: LocalEvent, investigation_issuer: int | None, alive: set[int]) -> int:
        """Who decides on ``ev`` (``me`` means: decide locally, no message)."""
        if self.mode == "centralized":
            return self.master
        if ev.event == EVENT_TARGET_REACHED and investigation_issuer is not None:
            return investigation_issuer
        if ev.event == EVENT_VEHICLE_LOST:
            return min(alive | {self.me})
        if ev.event == EVENT_VEHICLE_BACK:
            return min((alive - {ev.ref}) | {self.me})
        return self.me

    def post(self, ev: LocalEvent) -> None:
        """An event to decide on (witnessed here or received as a report)."""
        self._queue.append(ev)

    def request(self, task: int, route=None, vehicles: tuple[int, ...] = (), lead: int = 0) -> None:
        """A decision asked for from outside the rules (a ground station's mission for the
        team, docs/mavlink.md): issued at the next :meth:`decide`, stamped ``lead`` ticks on."""
        self._requested.append((task, route, tuple(vehicles), int(lead)))

    def lead(self, rule_lead: int, measured) -> int:
        """A rule's lead in ticks: fixed, or (``AUTO_LEAD``) ``measured(lead_max)``, the
        channel's estimate from its ack round trips, bounded by the mission's maximum."""
        if rule_lead != AUTO_LEAD:
            return rule_lead
        return self.lead_max if measured is None else min(self.lead_max, measured(self.lead_max))

    def decide(self, k: int, replica, seq, measured=None) -> list[Decision]:
        """Decisions to issue at tick ``k`` (stamped ``k`` + the rule's lead time)."""
        out: list[Decision] = []
        ids = replica.plan.ids
        for rule in self.timed:
            if rule.tick == k and self.authority(rule.issuer, ids) == self.me:
                stamp = k + self.lead(rule.lead_ticks, measured)
                out.append(
                    Decision(self.me, seq(), rule.task, stamp, rule.ref, rule.point, rule.vehicles)
                )
        asked, self._requested = self._requested, []
        for task, route, vehicles, lead in asked:
            out.append(Decision(self.me, seq(), task, k + lead, 0, None, vehicles, route))
        queue, self._queue = self._queue, []
        changed: set[int] = set()  # vehicles declared lost or back in this call
        for ev in queue:
            rule = self.rule_for(ev.event)
            if rule is None:
                continue
            stamp = k + self.lead(rule.lead_ticks, measured)
            if ev.event == EVENT_TARGET_DETECTED:
                if (rule.task, ev.ref) in self._done or _decided(replica, rule.task, ev.ref):
                    continue
                ids: tuple[int, ...] = ()
                if rule.select > 0 and ev.point is not None:
                    ids = closest(replica, np.asarray(ev.point), rule.select, at=stamp)
                self._done.add((rule.task, ev.ref))
                out.append(Decision(self.me, seq(), rule.task, stamp, ev.ref, ev.point, ids))
            elif ev.event == EVENT_TARGET_REACHED:
                self._reached.setdefault(ev.ref, set()).add(ev.witness)
            elif ev.event == EVENT_VEHICLE_LOST:
                if ev.ref in changed or declared_lost(replica, ev.ref, rule.task, self.back_task):
                    continue  # already lost (by my decision or a teammate's)
                changed.add(ev.ref)
                out.append(Decision(self.me, seq(), rule.task, stamp, ev.ref, None, (ev.ref,)))
            elif ev.event == EVENT_VEHICLE_BACK:
                lost_rule = self.rule_for(EVENT_VEHICLE_LOST)
                d = replica.plan.dim
                if lost_rule is None or ev.point is None or len(ev.point) != 2 * d:
                    continue
                if ev.ref in changed or not declared_lost(
                    replica, ev.ref, lost_rule.task, rule.task
                ):
                    continue  # never declared lost (an outage shorter than the lease), or back
                changed.add(ev.ref)
                # after the loss in the total order, even if the loss is stamped ahead
                losses = [
                    dd.tick for dd in replica.log if dd.ref == ev.ref and dd.task == lost_rule.task
                ]
                stamp = max(stamp, max(losses) + 1)
                x = np.asarray(ev.point, dtype=float)
                # its reported state, carried straight on to the stamp (§1.8)
                ahead = (stamp - ev.tick) * replica.plan.dt
                state = np.concatenate([x[:d] + ahead * x[d:], x[d:]])
                if not np.all(np.abs(state) < 3.0e38):  # also NaN: float32 must carry it
                    continue  # a state no reference can restart from
                out.append(Decision(self.me, seq(), rule.task, stamp, ev.ref, state, (ev.ref,)))
        out += self._reevaluate(k, replica, seq, measured)
        return out

    def _reevaluate(self, k: int, replica, seq, measured) -> list[Decision]:
        """Rules whose condition is a state, checked at every tick, so that any change (a
        report, a lost vehicle, a decision applied) can complete them: an investigation is
        over when every investigator still active has reported reaching the target."""
        rule = self.rule_for(EVENT_TARGET_REACHED)
        if rule is None:
            return []
        out = []
        state = replica.current_state()
        for ref, got in self._reached.items():
            if (rule.task, ref) in self._done or _decided(replica, rule.task, ref):
                continue
            inv = investigators(replica, ref)
            if inv is None:
                continue
            # an investigator lost since the investigation has lost its role, back or not
            gone = lost_since(
                replica, _investigation(replica, ref), self.rule_for(EVENT_VEHICLE_LOST)
            )
            alive = {
                v
                for v in inv
                if state.active[replica.plan.index[v]] and v not in self.lost and v not in gone
            }
            if alive <= got:
                self._done.add((rule.task, ref))
                stamp = k + self.lead(rule.lead_ticks, measured)
                out.append(Decision(self.me, seq(), rule.task, stamp, ref, None, inv))
        return out

    @property
    def back_task(self) -> int | None:
        """Task number of the ``vehicle_back`` rule (None: a lost vehicle stays lost)."""
        rule = self.rule_for(EVENT_VEHICLE_BACK)
        return None if rule is None else rule.task


def _decided(replica, task: int, ref: int) -> bool:
    return any(d.task == task and d.ref == ref for d in replica.log)


def declared_lost(replica, vid: int, lost_task: int, back_task: int | None) -> bool:
    """In log order, the last ``lost_task`` / ``back_task`` decision about ``vid`` is a loss."""
    last = False
    for d in replica.log:
        if d.ref != vid:
            continue
        if d.task == lost_task:
            last = True
        elif back_task is not None and d.task == back_task:
            last = False
    return last


def _investigation(replica, ref: int) -> Decision | None:
    task = getattr(replica, "investigate_task", None)
    for d in replica.log:
        if d.task == task and d.ref == ref:
            return d
    return None


def lost_since(replica, dec: Decision | None, lost_rule) -> set[int]:
    """Vehicles declared lost in decisions stamped at or after ``dec``'s stamp."""
    if dec is None or lost_rule is None:
        return set()
    return {d.ref for d in replica.log if d.task == lost_rule.task and d.tick >= dec.tick}


def closest(replica, point: np.ndarray, count: int, at: int | None = None) -> tuple[int, ...]:
    """Ids of the ``count`` active vehicles whose canonical reference positions at tick ``at``
    (the stamp; default now) are closest to ``point`` (ties broken by id)."""
    plan = replica.plan
    pos = replica.positions() if at is None else replica.predicted_positions(at)
    d2 = np.sum((pos - point[None, : pos.shape[1]]) ** 2, axis=1)
    order = sorted((float(d2[i]), plan.ids[i]) for i in range(plan.n) if replica.state.active[i])
    return tuple(v for _, v in order[:count])


#: Task number of investigations, set by the mission builder (the ``target_detected`` rule).
def investigators(replica, ref: int, task: int | None = None) -> tuple[int, ...] | None:
    """Vehicles of the effective (first in log order) investigation of target ``ref``."""
    task = getattr(replica, "investigate_task", None) if task is None else task
    for d in replica.log:
        if d.task == task and d.ref == ref:
            return d.vehicles
    return None


def investigation_issuer(replica, ref: int) -> int | None:
    task = getattr(replica, "investigate_task", None)
    for d in replica.log:
        if d.task == task and d.ref == ref:
            return d.issuer
    return None


__all__ = [
    "AUTO_LEAD",
    "EVENTS",
    "DecisionMaker",
    "EventRule",
    "LocalEvent",
    "TimedRule",
    "closest",
    "declared_lost",
    "investigation_issuer",
    "investigators",
]
