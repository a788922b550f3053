"""The team replica: one vehicle's integration of every teammate's reference system (Fig. 10.1).

The replica holds the joint state ``X[k]`` (n, 2 dim) of the reference systems (10.5) of all
``n`` teammates, the decision log (totally ordered by (stamp, issuer, sequence), deduplicated
on (issuer, sequence)) and a bounded history (a ring buffer of the last ``H`` ticks).  It
implements the replay scheme of docs/ch10-cooperative.md §4.3:

* a decision stamped ``k_d >= k`` waits in the log and takes effect on the step
  ``k_d -> k_d + 1``;
* a decision stamped ``k - H <= k_d < k`` is applied by rewinding to ``X[k_d]``, rebuilding the
  mission state from the log, and re-integrating to ``k`` (overwriting the history);
* an older one is *stale*: it is not applied, and the divergence flag is raised.

The step ``X[k+1] = Phi(X[k], k, M[k])`` is one classical RK4 step of the vectorised team
dynamics with the mission state frozen at ``t_k`` (blends and ramps evaluated at stage times),
``t = k dt`` always computed from the integer tick (docs/ch10-cooperative.md §2.8).  So two replicas holding the
same log produce the same bits, and agreement comes from identical computation, not from
convergence (the cloud's orientation is a neutral mode, docs/ch10-cooperative.md §4.4).
"""

from __future__ import annotations

import bisect

import numpy as np

from refswarm.agents.plan import MissionState, TeamPlan, apply_decision, rejoined
from refswarm.comms.messages import Decision, quantised_digest
from refswarm.dynamics.team_reference import pair_list, team_steps
from refswarm.dynamics.trajectory_kernel import encode

NEW, DUPLICATE, PENDING, REPLAYED, STALE = "new", "duplicate", "pending", "replayed", "stale"


class Replica:
    """Reference systems of the whole team, a decision log and a bounded history."""

    def __init__(self, plan: TeamPlan, horizon_ticks: int = 3000) -> None:
        if horizon_ticks < 1:
            raise ValueError("horizon must be at least one tick")
        self.plan = plan
        self.H = int(horizon_ticks)
        self.k = 0
        self._hist = np.empty((self.H + 1,) + plan.X0.shape)
        self._hist[0] = plan.X0
        self.X = self._hist[0]  # X[k] is the ring's slot k % (H + 1), written in place
        self._written = 1  # slots 0 .. _written - 1 have been written (all once it wraps)
        self.log: list[Decision] = []
        self._orders: list[tuple[int, int, int]] = []
        self._keys: set[tuple[int, int]] = set()
        self.state: MissionState = plan.initial_state()  # fold of decisions stamped < k
        self.acc = np.zeros((plan.n, plan.dim))  # reference accelerations at tick k - 1
        self.diverged = False
        self.stale = 0
        self.replayed_ticks = 0
        # rows a "back" decision reset at its stamp: index -> accumulated jump (read and
        # cleared by the vehicle that owns the row, to keep its setpoint continuous)
        self.jumps: dict[int, np.ndarray] = {}
        self.rejoins: set[tuple[int, int]] = set()  # (stamp, vehicle index) of each return
        d = plan.dim
        self._obst = np.ascontiguousarray(plan.obstacles, dtype=float).reshape(-1, d)
        self._gains = plan.params.gains
        self._fpar = plan.params.packed
        self._pairs = pair_list(plan.n, d)  # a cache of the kernel (changes no result)
        self._prog_M: MissionState | None = None
        self._prog = None
        self._journal: _Journal | None = None

    def __deepcopy__(self, memo) -> Replica:
        """An exact copy (a speculative batch's checkpoint copies the whole vehicle every
        batch).  The mission states, their compiled programs and the plan's arrays are values
        (never modified in place: :func:`refswarm.agents.plan.apply_decision` makes a new
        state) and are shared.  The history ring is shared too when ``memo`` already maps it
        (:meth:`journal` keeps what the original then overwrites); otherwise the copy has its
        own ring, with the slots not yet written (ticks beyond ``k`` before the ring has
        wrapped: never read) left unfilled."""
        import copy

        new = Replica.__new__(Replica)
        memo[id(self)] = new
        for value in (self.state, self._prog_M, self._prog, self._gains, self._fpar, self._obst):
            if value is not None:
                memo.setdefault(id(value), value)
        d = dict(self.__dict__)
        hist = d.pop("_hist")
        d.pop("X")
        d["_journal"] = None
        new.__dict__.update(copy.deepcopy(d, memo))
        if id(hist) in memo:
            new._hist = memo[id(hist)]
        else:
            written = min(self._written, hist.shape[0])
            new._hist = np.empty_like(hist)
            new._hist[:written] = hist[:written]
        new.X = new._hist[self.k % (self.H + 1)]
        return new

    # ----------------------------------------------------------------- journal
    def journal(self) -> None:
        """Start keeping the history slots this replica overwrites from now on, so that
        :meth:`undo_journal` can put the ring back as it is now (a checkpoint that shares
        the ring costs the slots a batch writes, not the whole history)."""
        self._journal = _Journal(self.H + 1)

    def end_journal(self) -> None:
        self._journal = None

    def undo_journal(self) -> None:
        """Write back every slot overwritten since :meth:`journal` (and stop keeping them)."""
        j, self._journal = self._journal, None
        if j is not None:
            j.undo(self._hist)

    def _writing(self, first: int, last: int) -> None:
        """Ticks ``first .. last`` of the ring are about to be written."""
        if self._journal is not None:
            self._journal.keep(self._hist, first, last)

    # ----------------------------------------------------------------- integration
    def _load(self, M: MissionState) -> None:
        """The compiled inputs of mission state ``M``: its trajectory program (encoded once
        per mission state, shared by the replicas of a process) and its ``beta`` ramp."""
        prog = M._program
        if prog is None:
            prog = M._program = encode(M.traj, self.plan.dim)
        self._prog = prog
        self._ext = np.zeros((3, max(len(prog.external), 1), 3, self.plan.dim))
        one = np.ones((1, 1))
        if M._uniform:
            mode, s, T, S0, S1 = 0.0, 0.0, 0.0, one, one
        elif M.scale_ramp is None:
            mode, s, T, S0, S1 = 1.0, 0.0, 0.0, one, M.scale
        else:
            s, T, S0, S1 = M.scale_ramp
            mode = 2.0
        self._ramp = np.array([*M.beta_ramp, mode, s, T], dtype=float)
        self._S0 = np.ascontiguousarray(S0, dtype=float)
        self._S1 = np.ascontiguousarray(S1, dtype=float)
        self._batch_ok = not prog.external
        self._prog_M = M

    def _apply_due(self) -> None:
        """Fold the decisions stamped exactly ``k`` into the mission state."""
        i = bisect.bisect_left(self._orders, (self.k, -1, -1))
        while i < len(self.log) and self.log[i].tick == self.k:
            before = self.state
            self.state = apply_decision(before, self.log[i], self.plan)
            for row, x in rejoined(before, self.state, self.log[i], self.plan, self.X):
                self._writing(self.k, self.k)
                # a vehicle back in the team: its reference restarts from the state the
                # decision carries (docs/ch10-cooperative.md §1.8), X[k] is overwritten
                self.jumps[row] = self.jumps.get(row, 0.0) + (x - self.X[row])
                self.X[row] = x
                self.rejoins.add((self.k, row))
            i += 1

    def _run(self, nsteps: int) -> None:
        """``nsteps`` steps under the current mission state, one compiled call."""
        M = self.state
        if M is not self._prog_M or M._program is not self._prog:
            self._load(M)
        k = self.k
        h = self.plan.dt
        if not self._batch_ok:
            nsteps = 1
            for e, t in enumerate((k * h, k * h + 0.5 * h, (k + 1) * h)):
                self._prog.fill_external(t, self._ext[e])
        prog = self._prog
        self._writing(k + 1, k + nsteps)
        team_steps(
            self._hist,
            k,
            nsteps,
            h,
            self._gains,
            self._fpar,
            self._ramp,
            self._S0,
            self._S1,
            M.pair_mask,
            self._obst,
            prog.nodes,
            prog.params,
            prog.roots,
            self._ext,
            self.acc,
            *self._pairs,
        )
        self.k = k + nsteps
        self._written = max(self._written, self.k + 1)
        self.X = self._hist[self.k % (self.H + 1)]

    def step(self) -> None:
        """``X[k+1] = Phi(X[k], k, M[k])`` (one RK4 step, compiled) and ``k += 1``."""
        self._apply_due()
        self._run(1)

    def advance_to(self, k: int) -> None:
        """Step to tick ``k``: between two decision stamps (and at most one history length)
        in one compiled call."""
        while self.k < k:
            self._apply_due()
            j = bisect.bisect_left(self._orders, (self.k + 1, -1, -1))
            stop = k if j == len(self._orders) else min(k, self._orders[j][0])
            self._run(max(1, min(stop - self.k, self.H)))

    # ----------------------------------------------------------------- decisions
    def has(self, dec: Decision) -> bool:
        return dec.key in self._keys

    def insert(self, dec: Decision) -> str:
        """Add a decision to the log; rewind and re-integrate if its stamp is in the past."""
        if dec.key in self._keys:
            return DUPLICATE
        if dec.tick < self.k - self.H:
            self.stale += 1
            self.diverged = True
            return STALE
        self._keys.add(dec.key)
        pos = bisect.bisect_left(self._orders, dec.order)
        self._orders.insert(pos, dec.order)
        self.log.insert(pos, dec)
        if dec.tick >= self.k:
            return PENDING
        self._rewind(dec.tick)
        return REPLAYED

    def rebuild(self, decisions=()) -> int:
        """Catch-up after an outage longer than the history: add ``decisions`` (stale ones
        included) to the log and re-integrate from the initial state to the current tick.

        The replica is a pure function of the plan and the log (docs/ch10-cooperative.md §4.2), so the result is
        bit-identical to a teammate's that holds the same log.  Returns the decisions added.
        """
        added = 0
        for dec in decisions:
            if dec.key in self._keys:
                continue
            self._keys.add(dec.key)
            pos = bisect.bisect_left(self._orders, dec.order)
            self._orders.insert(pos, dec.order)
            self.log.insert(pos, dec)
            added += 1
        k_now = self.k
        self.k = 0
        self._writing(0, 0)
        self._hist[0] = self.plan.X0
        self.X = self._hist[0]
        self.state = self.plan.initial_state()
        self.replayed_ticks += k_now
        self.advance_to(k_now)
        self.diverged = False
        return added

    def predicted_positions(self, k: int) -> np.ndarray:
        """Reference positions at a future tick ``k`` from the log held now (a decision that
        consults the team at a stamp ahead of now reads them; this replica is unchanged)."""
        if k <= self.k:
            return self.positions()
        ahead = Replica.__new__(Replica)
        ahead.__dict__.update(self.__dict__)
        # its own buffers: the history ring and the accelerations are written in place
        ahead.H = 1
        ahead._hist = np.empty((2,) + self.X.shape)
        ahead._hist[self.k % 2] = self.X
        ahead.acc = self.acc.copy()
        ahead.jumps = {}
        ahead.rejoins = set()
        ahead._journal = None
        ahead._pairs = pair_list(self.plan.n, self.plan.dim)
        ahead._prog_M = None
        ahead.advance_to(k)
        return ahead.positions().copy()

    def _rewind(self, k_d: int) -> None:
        k_now = self.k
        self.k = k_d
        self.X = self._hist[k_d % (self.H + 1)]
        state = self.plan.initial_state()
        for d in self.log:
            if d.tick >= k_d:
                break
            state = apply_decision(state, d, self.plan)
        self.state = state
        self.replayed_ticks += k_now - k_d
        self.advance_to(k_now)

    # ----------------------------------------------------------------- views
    def state_at(self, k: int) -> np.ndarray:
        """Stored ``X[k]`` (within the history horizon)."""
        if not (self.k - self.H <= k <= self.k):
            raise KeyError(f"tick {k} is outside the stored history [{self.k - self.H}, {self.k}]")
        return self._hist[k % (self.H + 1)]

    def history(self, k0: int, k1: int) -> np.ndarray:
        """Stored states for ticks ``k0 .. k1`` inclusive, shape (k1 - k0 + 1, n, 2 dim)."""
        return np.stack([self.state_at(k) for k in range(k0, k1 + 1)])

    def positions(self) -> np.ndarray:
        return self.X[:, : self.plan.dim]

    def digest(self, k: int | None = None) -> bytes:
        """Quantised checksum of ``X[k]`` (default: now)."""
        return quantised_digest(self.X if k is None else self.state_at(k))

    def current_state(self) -> MissionState:
        """Mission state that will drive the next step (including decisions stamped ``k``)."""
        state = self.state
        i = bisect.bisect_left(self._orders, (self.k, -1, -1))
        while i < len(self.log) and self.log[i].tick == self.k:
            state = apply_decision(state, self.log[i], self.plan)
            i += 1
        return state


__all__ = ["DUPLICATE", "NEW", "PENDING", "REPLAYED", "Replica", "STALE"]


class _Journal:
    """The contents the history slots had at :meth:`Replica.journal`, each slot kept once,
    just before its first overwrite (every write of the ring announces its ticks first)."""

    def __init__(self, slots: int) -> None:
        self.slots = slots
        self.have = np.zeros(slots, dtype=bool)
        self.kept: list[tuple[np.ndarray, np.ndarray]] = []  # (slot indices, their contents)

    def keep(self, hist: np.ndarray, first: int, last: int) -> None:
        if first == last:  # one step (a vehicle's tick)
            s = first % self.slots
            if not self.have[s]:
                self.have[s] = True
                self.kept.append((s, hist[s].copy()))
            return
        # ticks written in this order: a slot's first overwrite is its lowest tick here
        idx = np.arange(first, min(last, first + self.slots - 1) + 1) % self.slots
        idx = idx[~self.have[idx]]
        if idx.size:
            self.have[idx] = True
            self.kept.append((idx, hist[idx]))  # fancy indexing: a copy

    def undo(self, hist: np.ndarray) -> None:
        for idx, rows in self.kept:
            hist[idx] = rows
