"""What a vehicle process reports at the end of a run, and its stand-in in the launcher.

The scoring code (:mod:`refswarm.missions.scoring`) reads vehicles through a handful of attributes
(``id``, ``lost``, ``applied``, ``issued``, ``replica.log/k/H/history``, ``channel.counters``,
``mover.saturation_violations``, ``reports_sent``, ``checksum_mismatches``).
:func:`summary` turns a live :class:`refswarm.agents.vehicle.Vehicle` into a JSON header plus,
when asked, its replica history; :class:`VehicleRecord` rebuilds those attributes in the
launcher, so the in-process and the multi-process runs are scored by the same code.

The header always carries the SHA-256 of the history (:func:`history_digest`).  At the end of
a run a vehicle sends the header only, and the launcher takes the history from the canonical
replica where the digests agree (the same bytes), and asks for it where they do not: a
replica history is ``n x 2 dim`` floats per tick of the horizon, 2 MB per vehicle for 64
teammates and 10 s, and a team sending all of them at once jammed the launcher's link.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict
from types import SimpleNamespace

import numpy as np

from refswarm.agents.vehicle import ApplyRecord
from refswarm.comms.messages import Decision, Route
from refswarm.comms.reliable import ChannelCounters


def decision_to_list(d: Decision) -> list:
    out = [d.issuer, d.seq, d.task, d.tick, d.ref, d.point, list(d.vehicles)]
    if d.route is not None:
        r = d.route
        out.append([[list(p) for p in r.points], list(r.holds), list(r.speeds)])
    return out


def decision_from_list(x: list) -> Decision:
    issuer, seq, task, tick, ref, point, vehicles = x[:7]
    route = None
    if len(x) > 7 and x[7] is not None:
        pts, holds, speeds = x[7]
        route = Route(tuple(tuple(p) for p in pts), tuple(holds), tuple(speeds))
    point = None if point is None else tuple(point)
    return Decision(issuer, seq, task, tick, ref, point, vehicles, route)


def history_digest(hist: np.ndarray) -> str:
    """SHA-256 (hex) of a replica history: its shape and its float64 bytes."""
    h = np.ascontiguousarray(hist, dtype=np.float64)
    return hashlib.sha256(repr(h.shape).encode() + h.tobytes()).hexdigest()


def replica_history(v) -> np.ndarray:
    """Vehicle ``v``'s stored replica history, ticks ``max(0, k - H) .. k``."""
    rep = v.replica
    return rep.history(max(0, rep.k - rep.H), rep.k)


def summary(
    v, endpoint=None, history: bool = True, hist: np.ndarray | None = None
) -> tuple[dict, dict[str, np.ndarray]]:
    """JSON-able header and arrays describing vehicle ``v`` at the end of a run; the replica
    history (``hist`` if given: :func:`replica_history`) among the arrays only if
    ``history``, its digest in the header always."""
    rep = v.replica
    k0 = max(0, rep.k - rep.H)
    hist = replica_history(v) if hist is None else hist
    counters = asdict(v.channel.counters)
    head = {
        "type": "summary",
        "id": v.id,
        "lost": bool(v.lost),
        "log": [decision_to_list(d) for d in rep.log],
        "issued": [decision_to_list(d) for d in v.issued],
        "applied": [asdict(a) for a in v.applied],
        "k": rep.k,
        "H": rep.H,
        "k0": k0,
        "stale": rep.stale,
        "history_digest": history_digest(hist),
        "counters": counters,
        "saturation_violations": int(v.mover.saturation_violations),
        "ideal": type(v.mover).__name__ == "IdealMover",
        "reports_sent": len(v.reports_sent),
        "checksum_mismatches": v.checksum_mismatches,
        "checksums_compared": v.checksums_compared,
        "detected": sorted(v.detected),
    }
    if endpoint is not None:
        ec = asdict(endpoint.counters)
        head["endpoint"] = ec
        head["stats"] = {
            "bytes": endpoint.stats.bytes,
            "messages": endpoint.stats.messages,
            "by_kind": endpoint.stats.by_kind,
        }
    return head, ({"history": hist} if history else {})


class _ReplicaRecord:
    def __init__(
        self, log, k: int, H: int, k0: int, hist: np.ndarray | None, stale: int, digest=None
    ) -> None:
        self.log = log
        self.k, self.H, self.k0 = k, H, k0
        self._h = hist  # None until the launcher fills it (VehicleRecord.take_history)
        self.stale = stale
        self.digest = digest

    @property
    def has_history(self) -> bool:
        return self._h is not None

    def state_at(self, k: int) -> np.ndarray:
        if not (self.k0 <= k <= self.k):
            raise KeyError(f"tick {k} is outside the reported history [{self.k0}, {self.k}]")
        return self._h[k - self.k0]

    def history(self, k0: int, k1: int) -> np.ndarray:
        return self._h[k0 - self.k0 : k1 - self.k0 + 1]


class VehicleRecord:
    """A vehicle of a multi-process run as the scoring sees it (built from its summary)."""

    def __init__(self, vid: int, index: int) -> None:
        self.id = vid
        self.i = index
        self.lost = True  # until a summary says otherwise
        self.crashed = False
        self.applied: list[ApplyRecord] = []
        self.issued: list[Decision] = []
        self.replica = _ReplicaRecord([], 0, 0, 0, np.zeros((1, 0, 0)), 0)
        self.channel = SimpleNamespace(counters=ChannelCounters())
        self.mover = SimpleNamespace(saturation_violations=0, ideal=True)
        self.reports_sent: list = []
        self.checksum_mismatches = 0
        self.checksums_compared = 0
        self.detected: set[int] = set()
        self.endpoint: dict = {}
        self.stats = {"bytes": 0, "messages": 0, "by_kind": {}}
        self.have_summary = False

    def load(self, head: dict, arrays: dict[str, np.ndarray]) -> None:
        self.have_summary = True
        self.lost = bool(head["lost"])
        log = [decision_from_list(x) for x in head["log"]]
        digest = head.get("history_digest")
        hist = arrays.get("history")
        if hist is not None:
            hist = np.array(hist)
            if digest is not None and history_digest(hist) != digest:
                raise ValueError("the replica history does not match its digest")
        elif not isinstance(digest, str):
            raise ValueError("a summary without its history carries the history's digest")
        self.replica = _ReplicaRecord(
            log, head["k"], head["H"], head["k0"], hist, head["stale"], digest
        )
        self.issued = [decision_from_list(x) for x in head["issued"]]
        self.applied = [ApplyRecord(**a) for a in head["applied"]]
        c = ChannelCounters(**head["counters"])
        ep = head.get("endpoint") or {}
        c.rejected_forged += ep.get("rejected_forged", 0)
        c.rejected_malformed += ep.get("rejected_malformed", 0)
        c.rejected_replayed += ep.get("rejected_replayed", 0)
        self.channel = SimpleNamespace(counters=c)
        self.mover = SimpleNamespace(
            saturation_violations=head["saturation_violations"], ideal=head["ideal"]
        )
        self.reports_sent = [None] * head["reports_sent"]
        self.checksum_mismatches = head["checksum_mismatches"]
        self.checksums_compared = head["checksums_compared"]
        self.detected = set(head["detected"])
        self.endpoint = ep
        self.stats = head.get("stats", self.stats)

    def take_history(self, hist: np.ndarray) -> bool:
        """Fill the replica history of a summary sent without it: ``hist`` (the vehicle's own,
        asked for, or the canonical one) is taken only if its digest is the summary's."""
        rep = self.replica
        shape = (rep.k - rep.k0 + 1,)
        if hist.shape[:1] != shape or history_digest(hist) != rep.digest:
            return False
        rep._h = hist
        return True


__all__ = [
    "VehicleRecord",
    "decision_from_list",
    "decision_to_list",
    "history_digest",
    "replica_history",
    "summary",
]
