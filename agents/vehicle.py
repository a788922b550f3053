"""One vehicle of Figure 10.1, composed in one visible place.

``Vehicle`` wires together, and owns nothing else:

* the **replica** (:class:`refswarm.agents.replica.Replica`): every teammate's reference system;
* the **link endpoint** with repair (:class:`refswarm.comms.reliable.ReliableChannel`);
* the **decision maker** (:class:`refswarm.agents.decisions.DecisionMaker`) and local intelligence
  (sensing targets within a radius of the *actual* position; an investigator noticing it has
  reached its target);
* the **tracked setpoint** ``S_i = X_i + c`` with the private correction ``c`` of docs/ch10-cooperative.md §4.3
  rule 4, so a replay never makes the setpoint jump;
* the **mover** (plant + motion controller, :mod:`refswarm.agents.vehicle_kinds`).

One call of :meth:`Vehicle.tick` at tick ``k`` does, in this order: receive (decisions into
the replica, rewinding if late; reports into the decision maker), sense, decide and send,
repair, advance the replica ``k -> k+1``, advance the setpoint and the mover.  Local sensing
never enters the reference systems directly, only through decisions (docs/ch10-cooperative.md §4.6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from refswarm.agents.decisions import (
    DecisionMaker,
    LocalEvent,
    investigation_issuer,
    investigators,
)
from refswarm.agents.replica import DUPLICATE, REPLAYED, STALE, Replica
from refswarm.agents.vehicle_kinds import Mover, Setpoint
from refswarm.comms.messages import (
    EVENT_LOG_REQUEST,
    EVENT_TARGET_DETECTED,
    EVENT_TARGET_REACHED,
    EVENT_VEHICLE_BACK,
    EVENT_VEHICLE_LOST,
    KIND_REPORT,
    Checksum,
    Decision,
    Report,
)
from refswarm.comms.reliable import ReliableChannel

#: Status of a decision applied by rebuilding the replica from the start (catch-up).
REBUILT = "rebuilt"


@dataclass(frozen=True)
class Target:
    """A target of the mission (ground truth, only sensed)."""

    index: int
    position: np.ndarray
    detection_radius: float
    identification_radius: float


@dataclass
class ApplyRecord:
    """When this vehicle got a decision, and what the replica did with it."""

    vehicle: int
    issuer: int
    seq: int
    task: int
    stamp: int
    received: int
    status: str


def expm2(A: np.ndarray, t: float) -> np.ndarray:
    """``exp(A t)`` of a real 2 x 2 matrix in closed form (Cayley-Hamilton): with
    ``s = tr(A) / 2`` and ``q^2 = s^2 - det(A)``, ``exp(A t) = e^(s t) [f0 I + f1 (A - s I)]``,
    ``f0 = cosh(q t)``, ``f1 = sinh(q t) / q`` (``cos``, ``sin`` for ``q^2 < 0``; ``1, t`` for a
    double eigenvalue, the critically damped blend).  SciPy's ``expm`` needs scipy.linalg,
    about 17 MB and 0.25 s in a vehicle process."""
    s = 0.5 * (A[0, 0] + A[1, 1])
    disc = s * s - (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0])
    if disc > 0.0:
        q = math.sqrt(disc)
        f0, f1 = math.cosh(q * t), math.sinh(q * t) / q
    elif disc < 0.0:
        q = math.sqrt(-disc)
        f0, f1 = math.cos(q * t), math.sin(q * t) / q
    else:
        f0, f1 = 1.0, t
    return math.exp(s * t) * (f0 * np.eye(2) + f1 * (A - s * np.eye(2)))


@dataclass
class SetpointBlend:
    """The private correction ``c`` of docs/ch10-cooperative.md §4.3 rule 4: ``c'' + 2 zeta_b w_b c' + w_b^2 c = 0``.

    Integrated exactly per tick (matrix exponential, :func:`expm2`), per axis.
    """

    dim: int
    dt: float
    omega: float = 2.0
    zeta: float = 1.0
    c: np.ndarray = field(init=False)
    cv: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        w, z = self.omega, self.zeta
        self._A = np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]])
        self._E: np.ndarray | None = None  # exp(A dt), formed at the first correction
        self.c = np.zeros(self.dim)
        self.cv = np.zeros(self.dim)
        self._idle = True  # c = c' = 0: nothing to integrate (most ticks of most runs)
        self._zero_accel = self._A[1, 0] * self.c + self._A[1, 1] * self.cv
        # hold: keep the offset c, only damp its rate (c'' = -2 w c'), while the vehicle's own
        # reference is inactive in its replica (declared lost, not yet back: §1.8)
        self.hold = False

    def jump(self, dp: np.ndarray, dv: np.ndarray) -> None:
        self.c = self.c - dp
        self.cv = self.cv - dv
        self._idle = not (np.any(self.c) or np.any(self.cv))

    def accel(self) -> np.ndarray:
        if self._idle:
            return self._zero_accel
        if self.hold:
            return self._A[1, 1] * self.cv
        return self._A[1, 0] * self.c + self._A[1, 1] * self.cv

    def step(self) -> None:
        if self._idle:
            return
        if self.hold:
            r = -self._A[1, 1]  # 2 zeta w
            q = math.exp(-r * self.dt)
            self.c, self.cv = self.c + self.cv * ((1.0 - q) / r), self.cv * q
            return
        E = self._E
        if E is None:
            E = self._E = expm2(self._A, self.dt)
        c, cv = self.c, self.cv
        self.c, self.cv = E[0, 0] * c + E[0, 1] * cv, E[1, 0] * c + E[1, 1] * cv
        if np.max(np.abs(self.c)) < 1e-12 and np.max(np.abs(self.cv)) < 1e-12:
            self.c = np.zeros(self.dim)
            self.cv = np.zeros(self.dim)
            self._idle = True


class Vehicle:
    """Plant + motion controller + replica + link endpoint + local intelligence."""

    def __init__(
        self,
        vid: int,
        replica: Replica,
        channel: ReliableChannel,
        decider: DecisionMaker,
        mover: Mover,
        targets: tuple[Target, ...] = (),
        blend_omega: float = 2.0,
        checksum_period: int = 0,
        ignore_stamps: bool = False,
    ) -> None:
        self.id = vid
        self.replica = replica
        self.channel = channel
        self.decider = decider
        self.mover = mover
        self.targets = targets
        plan = replica.plan
        self.i = plan.index[vid]
        self.dim = plan.dim
        self.blend = SetpointBlend(plan.dim, plan.dt, omega=blend_omega)
        self.applied: list[ApplyRecord] = []
        self.issued: list[Decision] = []
        self.reports_sent: list[Report] = []
        self.detected: set[int] = set()
        self.reported: set[int] = set()  # targets a teammate reported (overheard)
        self.reached: set[int] = set()
        self.alive_peers = set(plan.ids) - {vid}
        self.lost = False
        self.cut_off = False  # my own link is down (an outage): I hear nobody
        self.checksum_period = checksum_period
        self.ignore_stamps = ignore_stamps  # ablation only: apply late decisions at receipt
        self.checksum_mismatches = 0
        self.rebuilds = 0
        self.checksums_compared = 0
        self._prev_acc: np.ndarray | None = None
        p0, v0 = self._own()
        z = np.zeros(plan.dim)
        self.setpoint = Setpoint(p0.copy(), v0.copy(), z, z)

    # ----------------------------------------------------------------- setpoint
    def _own(self) -> tuple[np.ndarray, np.ndarray]:
        X = self.replica.X[self.i]
        return X[: self.dim], X[self.dim :]

    # ----------------------------------------------------------------- one tick
    def tick(self, k: int) -> None:
        """Advance from tick ``k`` to ``k + 1`` (see the module docstring for the order)."""
        if self.lost:
            return
        rep = self.replica
        msgs, presence = self.channel.poll(k)
        for ev in presence:
            if ev.vehicle == self.id:
                self._own_link(ev.alive, k)
            elif ev.alive:
                self.alive_peers.add(ev.vehicle)  # heard again: the back report decides
            else:
                self.alive_peers.discard(ev.vehicle)
                old_master = self.decider.master
                if self.decider.lose(ev.vehicle, rep.plan.ids):
                    self._hand_over(old_master, k)
                self._local(LocalEvent(EVENT_VEHICLE_LOST, ev.vehicle, k, self.id), k)
        for rep_heard in self.channel.overheard:
            if rep_heard.event == EVENT_TARGET_DETECTED:
                self.reported.add(rep_heard.ref)
        self.channel.overheard.clear()
        for msg in msgs:
            if isinstance(msg, Decision):
                self._receive_decision(msg, k)
            elif isinstance(msg, Report) and msg.event == EVENT_LOG_REQUEST:
                for dec in rep.log:  # catch-up: my decision log, to the vehicle that asked
                    self.channel.send_copy(dec, k, {msg.issuer})
            elif isinstance(msg, Report) and msg.event == EVENT_VEHICLE_BACK:
                self._heard_back(msg, k)
            elif isinstance(msg, Report):
                self.decider.post(LocalEvent(msg.event, msg.ref, msg.tick, msg.issuer, msg.point))
            elif isinstance(msg, Checksum):
                self._compare_checksum(msg)
        self._sense(k)
        issued = self.decider.decide(k, rep, self.channel.next_seq, self.channel.lead_ticks)
        back_task = self.decider.back_task
        for dec in issued:
            self.issued.append(dec)
            self._receive_decision(dec, k)
            self.channel.send(dec, k, due=dec.tick)
            if dec.task == back_task and dec.point is not None:
                # what the returner missed from issuers not present to repair it themselves
                # (each present one resumes repair of its own decisions, comms/reliable.py)
                for old in rep.log:
                    if old.issuer not in self.alive_peers | {self.id}:
                        self.channel.send_copy(old, k, {dec.ref})
        for msg in msgs:  # a decision that acts on a report acknowledges it (it is repaired)
            if isinstance(msg, Report) and msg.event != EVENT_LOG_REQUEST and self._answered(msg):
                self.channel.answer(KIND_REPORT, msg.issuer, msg.seq)
        if self.checksum_period and k > 0 and k % self.checksum_period == 0:
            self.channel.send_unreliable(Checksum(self.id, k, rep.digest()), k)
        self.channel.service(k)
        # reference k -> k+1; the setpoint of tick k uses the acceleration at X[k]
        rep.step()
        jump = rep.jumps.pop(self.i, None)
        rep.jumps.clear()
        if jump is not None:  # I am back: my reference restarts from my reported state
            self.blend.jump(jump[: self.dim], jump[self.dim :])
        self.blend.hold = not rep.state.active[self.i]
        sp_k = self._setpoint_at_k(rep.acc[self.i])
        self.blend.step()
        p1, v1 = self._own()
        end = Setpoint(p1 + self.blend.c, v1 + self.blend.cv, sp_k.a, sp_k.j)
        self.mover.step(sp_k, rep.plan.dt, end)
        self.setpoint = end

    def _setpoint_at_k(self, acc_k: np.ndarray) -> Setpoint:
        # replica.X is already X[k+1]; rebuild S[k] from the stored history
        Xk = self.replica.state_at(self.replica.k - 1)[self.i]
        b = self.blend
        a = acc_k + b.accel()
        j = np.zeros(self.dim) if self._prev_acc is None else (a - self._prev_acc) / b.dt
        self._prev_acc = a
        return Setpoint(Xk[: self.dim] + b.c, Xk[self.dim :] + b.cv, a, j)

    def _receive_decision(self, dec: Decision, k: int) -> None:
        if self.ignore_stamps and dec.tick < k:
            # ABLATION (docs/ch10-cooperative.md §5 "stamp beats no stamp"): pretend the decision was stamped now
            dec = replace(dec, tick=k)
        before = self.replica.X[self.i].copy()
        status = self.replica.insert(dec)
        if status != DUPLICATE and dec.task == self.decider.back_task:
            old_master = self.decider.master
            if self.decider.restore(dec.ref, self.replica.plan.ids):
                self._hand_over(old_master, k)
        if status == STALE:
            # older than my history: rebuild from the start, and ask its issuer for the log
            self.replica.rebuild([dec])
            status = REBUILT
            self.rebuilds += 1
            ask = Report(
                self.id, self.channel.next_seq(), EVENT_LOG_REQUEST, k, 0, None, (dec.issuer,)
            )
            self.channel.send(ask, k, to={dec.issuer})
        self.replica.jumps.clear()  # a replay's jumps are in the delta below
        self.applied.append(
            ApplyRecord(self.id, dec.issuer, dec.seq, dec.task, dec.tick, k, status)
        )
        if status in (REPLAYED, REBUILT):
            delta = self.replica.X[self.i] - before
            self.blend.jump(delta[: self.dim], delta[self.dim :])
        if dec.issuer != self.id:
            for rep in self.reports_sent:
                if rep.event != EVENT_VEHICLE_LOST and self._answered(rep):
                    self.channel.settle(KIND_REPORT, rep.seq)

    def _own_link(self, alive: bool, k: int) -> None:
        """My own link went down (an outage) or came back.  Back, I tell the team where I am
        (my actual state): if it declared me lost, its decision maker declares me back."""
        self.cut_off = not alive
        if not alive or self.decider.rule_for(EVENT_VEHICLE_BACK) is None:
            return
        state = tuple(np.concatenate([self.mover.position(), self.mover.velocity()]))
        rep = Report(self.id, self.channel.next_seq(), EVENT_VEHICLE_BACK, k, self.id, state)
        self.reports_sent.append(rep)
        self.channel.send(rep, k)

    def _heard_back(self, msg: Report, k: int) -> None:
        """A teammate's back report: it is present again; the authority decides."""
        v = msg.issuer
        self.alive_peers.add(v)
        self.channel.rejoin(v, k)
        ev = LocalEvent(EVENT_VEHICLE_BACK, v, msg.tick, v, msg.point)
        if self.decider.addressee(ev, None, self.alive_peers) == self.id:
            self.decider.post(ev)

    def _local(self, ev: LocalEvent, k: int) -> None:
        """Route a witnessed event: decide here, or report it to the decision maker."""
        inv_issuer = investigation_issuer(self.replica, ev.ref)
        to = self.decider.addressee(ev, inv_issuer, self.alive_peers)
        if ev.event == EVENT_VEHICLE_LOST and to != self.id:
            return  # the decision maker sees the same presence change itself
        if to == self.id:
            self.decider.post(ev)
            return
        rep = Report(self.id, self.channel.next_seq(), ev.event, k, ev.ref, ev.point, (to,))
        self.reports_sent.append(rep)
        self.channel.send(rep, k, to={to})

    def _hand_over(self, old_master: int, k: int) -> None:
        """The Master was lost: re-route my reports it had not turned into decisions yet."""
        for rep in list(self.reports_sent):
            if rep.vehicles != (old_master,) or self._answered(rep):
                continue
            self._local(LocalEvent(rep.event, rep.ref, k, self.id, rep.point), k)

    def _answered(self, rep: Report) -> bool:
        if rep.event == EVENT_TARGET_DETECTED:
            task = self.replica.investigate_task
            return any(d.task == task and d.ref == rep.ref for d in self.replica.log)
        if rep.event == EVENT_VEHICLE_BACK:
            task = self.decider.back_task
            return any(
                d.task == task and d.ref == rep.issuer and d.tick >= rep.tick
                for d in self.replica.log
            )
        if rep.event == EVENT_TARGET_REACHED:
            rule = self.decider.rule_for(EVENT_TARGET_REACHED)
            return rule is not None and any(
                d.task == rule.task and d.ref == rep.ref for d in self.replica.log
            )
        return True

    def _sense(self, k: int) -> None:
        pos = self.mover.position()
        for tg in self.targets:
            e = pos - tg.position[: self.dim]
            d = math.sqrt(float(e @ e))  # np.linalg.norm's own formula, without its overhead
            if tg.index not in self.detected and d <= tg.detection_radius:
                self.detected.add(tg.index)
                known = tg.index in self.reported or any(
                    dd.ref == tg.index and dd.task == self.replica.investigate_task
                    for dd in self.replica.log
                )
                if not known:
                    self._local(
                        LocalEvent(EVENT_TARGET_DETECTED, tg.index, k, self.id, tuple(tg.position)),
                        k,
                    )
            if tg.index not in self.reached and d <= tg.identification_radius:
                inv = investigators(self.replica, tg.index)
                if inv is not None and self.id in inv:
                    self.reached.add(tg.index)
                    self._local(LocalEvent(EVENT_TARGET_REACHED, tg.index, k, self.id), k)

    def _compare_checksum(self, msg: Checksum) -> None:
        try:
            mine = self.replica.digest(msg.tick)
        except KeyError:
            return
        self.checksums_compared += 1
        if mine != msg.digest:
            self.checksum_mismatches += 1

    def fail(self, k: int) -> None:
        """The vehicle stops (it leaves the team; the others see it as lost)."""
        self.lost = True
        self.channel.ep.close(k)


__all__ = ["ApplyRecord", "SetpointBlend", "Target", "Vehicle"]
