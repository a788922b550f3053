"""The team replica: one vehicle's integration of every teammate's reference system (Fig. 10.1).

The replica holds the joint state ``X[k]`` (n, 2 dim) of the reference systems (10.5) of all
``n`` teammates, the decision log (totally ordered by (stamp, issuer, sequence), deduplicated
on (issuer, sequence)) and a bounded history (a ring buffer of the last ``H`` ticks).  It
implements the replay scheme of spec §4.3:

* a decision stamped ``k_d >= k`` waits in the log and takes effect on the step
  ``k_d -> k_d + 1``;
* a decision stamped ``k - H <= k_d < k`` is applied by rewinding to ``X[k_d]``, rebuilding the
  mission state from the log, and re-integrating to ``k`` (overwriting the history);
* an older one is *stale*: it is not applied, and the divergence flag is raised.

The step ``X[k+1] = Phi(X[k], k, M[k])`` is one classical RK4 step of the vectorised team
dynamics with the mission state frozen at ``t_k`` (blends and ramps evaluated at stage times),
``t = k dt`` always computed from the integer tick (spec §2.8).  So two replicas holding the
same log produce the same bits, and agreement comes from identical computation, not from
convergence (the cloud's orientation is a neutral mode, spec §4.4).
"""

from __future__ import annotations

import bisect

import numpy as np
from refswarm.agents.plan import MissionState, TeamPlan, apply_decision
from refswarm.comms.messages import Decision, quantised_digest
from refswarm.dynamics.team_reference import team_rhs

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
        self._obst = plan.obstacles

    # ----------------------------------------------------------------- integration
    def _rhs(self, t: float, X: np.ndarray, M: MissionState) -> np.ndarray:
        return team_rhs(X, M.desired(t), self.plan.params, M.beta(t), M.pair_mask, self._obst)

    def _apply_due(self) -> None:
        """Fold the decisions stamped exactly ``k`` into the mission state."""
        i = bisect.bisect_left(self._orders, (self.k, -1, -1))
        while i < len(self.log) and self.log[i].tick == self.k:
            self.state = apply_decision(self.state, self.log[i], self.plan)
            i += 1

    def step(self) -> None:
        """``X[k+1] = Phi(X[k], k, M[k])`` (one RK4 step) and ``k += 1``."""
        self._apply_due()
        h = self.plan.dt
        k = self.k
        t = k * h
        M = self.state
        X = self.X
        k1 = self._rhs(t, X, M)
        k2 = self._rhs(t + 0.5 * h, X + (0.5 * h) * k1, M)
        k3 = self._rhs(t + 0.5 * h, X + (0.5 * h) * k2, M)
        k4 = self._rhs((k + 1) * h, X + h * k3, M)
        self.X = X + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.acc = k1[:, self.plan.dim :]
        self.k = k + 1
        self._hist[self.k % (self.H + 1)] = self.X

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

        The replica is a pure function of the plan and the log (spec §4.2), so the result is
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
