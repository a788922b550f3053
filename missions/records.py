"""What a vehicle process reports at the end of a run, and its stand-in in the launcher.

The scoring code (:mod:`refswarm.missions.scoring`) reads vehicles through a handful of attributes
(``id``, ``lost``, ``applied``, ``issued``, ``replica.log/k/H/history``, ``channel.counters``,
``mover.saturation_violations``, ``reports_sent``, ``checksum_mismatches``).
:func:`summary` turns a live :class:`refswarm.agents.vehicle.Vehicle` into a JSON header plus its
replica history; :class:`VehicleRecord` rebuilds those attributes in the launcher, so the
in-process and the multi-process runs are scored by the same code.
"""

from __future__ import annotations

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


def summary(v, endpoint=None) -> tuple[dict, dict[str, np.ndarray]]:
    """JSON-able header and arrays describing vehicle ``v`` at the end of a run."""
    rep = v.replica
    k0 = max(0, rep.k - rep.H)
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
    return head, {"history": rep.history(k0, rep.k)}


class _ReplicaRecord:
    def __init__(self, log, k: int, H: int, k0: int, hist: np.ndarray, stale: int) -> None:
        self.log = log
        self.k, self.H, self.k0 = k, H, k0
        self._h = hist
        self.stale = stale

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
        self.replica = _ReplicaRecord(
            log, head["k"], head["H"], head["k0"], np.array(arrays["history"]), head["stale"]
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


__all__ = ["VehicleRecord", "decision_from_list", "decision_to_list", "summary"]
