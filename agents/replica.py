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
from refswarm.agents.plan import MissionState, TeamPlan, apply_decision
from refswarm.comms.messages import Decision, quantised_digest
from refswarm.dynamics.team_reference import rk4_kernel

NEW, DUPLICATE, PENDING, REPLAYED, STALE = "new", "duplicate", "pending", "replayed", "stale"


class Replica:
    """Reference systems of the whole team, a decision log and a bounded history."""

    def __init__(self, plan: TeamPlan, horizon_ticks: int = 3000) -> None:
        if horizon_ticks < 1:
            raise ValueError("horizon must be at least one tick")
        self.plan = plan
        self.H = int(horizon_ticks)
        self.k = 0
        self.X = plan.X0.astype(float).copy()
        self._hist = np.empty((self.H + 1,) + self.X.shape)
        self._hist[0] = self.X
        self.log: list[Decision] = []
        self._orders: list[tuple[int, int, int]] = []
        self._keys: set[tuple[int, int]] = set()
        self.state: MissionState = plan.initial_state()  # fold of decisions stamped < k
        self.acc = np.zeros((plan.n, plan.dim))  # reference accelerations at tick k - 1
        self.diverged = False
        self.stale = 0
        self.replayed_ticks = 0
        d = plan.dim
        self._obst = np.ascontiguousarray(plan.obstacles, dtype=float).reshape(-1, d)
        self._gains = plan.params.gains
        self._fpar = plan.params.packed
        self._des = np.empty((3, 3, plan.n, d))
        self._beta1 = np.empty((3, 1, 1))
        self._carry_M: MissionState | None = None
        self._carry_k = -1
        self._groups_M: MissionState | None = None
        self._groups: list = []

    # ----------------------------------------------------------------- integration
    def _groups_of(self, M: MissionState) -> list:
        """``(trajectory, index)`` per trajectory group of ``M``, the index as a slice or an
        int where it can be (basic indexing: a fraction of the cost of an index array)."""
        if self._groups_M is M:
            return self._groups
        out = []
        for tr, idx in M._groups:
            if idx.size == 1:
                ix = int(idx[0])
            elif np.all(np.diff(idx) == 1):
                ix = slice(int(idx[0]), int(idx[-1]) + 1)
            else:
                ix = idx
            out.append((tr, ix))
        self._groups_M, self._groups = M, out
        return out

    def _fill_desired(self, e: int, t: float, M: MissionState) -> None:
        """Desired triple of every vehicle at ``t`` into ``self._des[e]`` (one call per
        trajectory group of ``M``)."""
        P, V, A = self._des[e]
        for tr, ix in self._groups_of(M):
            P[ix], V[ix], A[ix] = tr(t)

    def _stage_inputs(self, k: int, M: MissionState) -> tuple[np.ndarray, np.ndarray]:
        """Desired triples and ``beta`` at the three stage times ``t_k``, ``t_k + h/2``,
        ``t_{k+1}`` of the RK4 step (``t`` always from the integer tick).  The values at
        ``t_{k+1}`` are those of the next step's ``t_k`` when the mission state is the same
        object (pure functions of ``(M, t)``: the same bits), so they are carried over."""
        h = self.plan.dt
        times = (k * h, k * h + 0.5 * h, (k + 1) * h)
        if self._carry_M is M and self._carry_k == k:
            self._des[0] = self._des[2]
        else:
            self._fill_desired(0, times[0], M)
        self._fill_desired(1, times[1], M)
        self._fill_desired(2, times[2], M)
        self._carry_M, self._carry_k = M, k + 1
        if M._uniform:
            betas = self._beta1
            betas[0, 0, 0] = M.beta_scalar(times[0])
            betas[1, 0, 0] = M.beta_scalar(times[1])
            betas[2, 0, 0] = M.beta_scalar(times[2])
        else:
            betas = np.ascontiguousarray(np.stack([M.beta(t) for t in times]), dtype=float)
        return self._des, betas

    def _apply_due(self) -> None:
        """Fold the decisions stamped exactly ``k`` into the mission state."""
        i = bisect.bisect_left(self._orders, (self.k, -1, -1))
        while i < len(self.log) and self.log[i].tick == self.k:
            self.state = apply_decision(self.state, self.log[i], self.plan)
            i += 1

    def step(self) -> None:
        """``X[k+1] = Phi(X[k], k, M[k])`` (one RK4 step, compiled) and ``k += 1``."""
        self._apply_due()
        k = self.k
        M = self.state
        des, betas = self._stage_inputs(k, M)
        X_new = np.empty_like(self.X)
        acc = np.empty((self.plan.n, self.plan.dim))
        rk4_kernel(
            self.X,
            self.plan.dt,
            des,
            self._gains,
            self._fpar,
            betas,
            M.pair_mask,
            self._obst,
            X_new,
            acc,
        )
        self.X = X_new
        self.acc = acc
        self.k = k + 1
        self._hist[self.k % (self.H + 1)] = X_new

    def advance_to(self, k: int) -> None:
        while self.k < k:
            self.step()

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
        self.X = self.plan.X0.astype(float).copy()
        self._hist[0] = self.X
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
        ahead._hist = np.empty((2,) + self.X.shape)
        ahead.H = 1
        # its own scratch buffers: the stage inputs carried from one step to the next live
        # there, and this replica must find its own again at its next step
        ahead._des = np.empty_like(self._des)
        ahead._beta1 = np.empty_like(self._beta1)
        ahead._carry_M, ahead._carry_k = None, -1
        ahead.advance_to(k)
        return ahead.positions().copy()

    def _rewind(self, k_d: int) -> None:
        k_now = self.k
        self.k = k_d
        self.X = self._hist[k_d % (self.H + 1)].copy()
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
