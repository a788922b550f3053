"""Scoring a run: metrics of docs/ch10-cooperative.md §5 and DESIGN.md, the pass criteria, ``score.json``.

The *canonical* trajectory ``X*`` (docs/ch10-cooperative.md §4.2) is recomputed after the run by a fresh replica
that holds the complete decision log from the start and keeps its whole history; every
vehicle's stored replica history is compared with it element by element.

Wall-clock fields (``wall_s``, ``realtime_factor``) are the only ones that differ between two
runs with the same seed.
"""

from __future__ import annotations

import math
import re

import numpy as np

from refswarm.agents.replica import Replica
from refswarm.comms.messages import state_message_size
from refswarm.missions.runner import RunResult

#: The metric keys DESIGN.md requires in every score.json.
METRIC_KEYS = (
    "duration_s",
    "wall_s",
    "realtime_factor",
    "vehicles",
    "vehicles_lost",
    "min_separation_m",
    "collisions",
    "min_obstacle_clearance_m",
    "tracking_rms_m",
    "targets_identified",
    "decisions",
    "decision_latency_max_s",
    "replica_divergence_max_m",
    "comm_bytes",
    "comm_messages",
    "baseline_broadcast_bytes",
    "saturation_violations",
)
#: The vehicles' own counters of their link and delivery (refswarm.comms.reliable).
LINK_COUNTERS = (
    "rejected_forged",
    "rejected_malformed",
    "rejected_replayed",
    "retransmissions",
    "acks",
    "reports",
    "stale_decisions",
    "repair_give_ups",
    "checksum_mismatches",
)
#: Traffic metrics: unknown (null) for a vehicle that ran past the last recorded tick.
TRAFFIC_METRICS = ("comm_bytes", "comm_messages", "bandwidth_saving", *LINK_COUNTERS)
#: Metrics computed from the vehicles' summaries: unknown (null) when one is missing.
SUMMARY_METRICS = (
    "vehicles_lost",
    "vehicles_back",
    "decisions",
    "decision_latency_max_s",
    "replica_divergence_max_m",
    "saturation_violations",
    "replicas_bit_identical",
    "decisions_undelivered",
    *TRAFFIC_METRICS,
)
#: Further metrics (docs/ch10-cooperative.md §5 claims) that criteria may use.
EXTRA_KEYS = (
    "bandwidth_saving",
    "replicas_bit_identical",
    "replica_divergence_transient_max_m",
    "tracking_transient_s",
    "tracking_transient_end_s",
    "decisions_undelivered",
    "final_min_separation_m",
    "final_max_desired_offset_m",
    "max_reference_speed_mps",
    "first_detection_s",
    *LINK_COUNTERS,
    "min_separation_t_s",
    "decision_lead_max_s",
    "decisions_applied_on_time",
    "decisions_applied_by_replay",
    "vehicles_back",
)
#: Unit and meaning of every metric a criterion may name (``refswarm schema`` lists them).
METRIC_DOCS = {
    "duration_s": ("s", "simulated duration"),
    "wall_s": ("s", "wall-clock time of the run"),
    "realtime_factor": ("1", "simulated seconds per wall-clock second"),
    "vehicles": ("count", "vehicles in the team"),
    "vehicles_lost": ("count", "vehicles lost (failures)"),
    "min_separation_m": ("m", "smallest distance between two live vehicles"),
    "collisions": ("count", "pairs coming closer than safety_distance_m"),
    "min_obstacle_clearance_m": ("m", "smallest vehicle-obstacle distance"),
    "tracking_rms_m": ("m", "RMS of actual position - own reference"),
    "targets_identified": ("count", "targets reached by their investigators"),
    "decisions": ("count", "global decisions issued"),
    "decision_latency_max_s": ("s", "largest send-to-apply delay of a decision"),
    "replica_divergence_max_m": ("m", "largest distance between a replica and the canonical"),
    "comm_bytes": ("B", "team traffic sent"),
    "comm_messages": ("count", "team messages sent"),
    "baseline_broadcast_bytes": ("B", "what 10 Hz position broadcasting would have sent"),
    "saturation_violations": ("count", "commands beyond an actuator's limits"),
    "bandwidth_saving": ("1", "baseline_broadcast_bytes / comm_bytes"),
    "replicas_bit_identical": ("bool", "every replica equals the canonical bit for bit"),
    "replica_divergence_transient_max_m": ("m", "divergence while late decisions are replayed"),
    "tracking_transient_s": ("s", "time a tracked setpoint was > 0.1 m off the canonical"),
    "tracking_transient_end_s": ("s", "last time a setpoint was > 0.1 m off the canonical"),
    "decisions_undelivered": ("count", "decisions some live vehicle never applied"),
    "final_min_separation_m": ("m", "min_separation_m over the final window"),
    "final_max_desired_offset_m": ("m", "largest reference-desired offset, final window"),
    "max_reference_speed_mps": ("m/s", "largest reference speed"),
    "first_detection_s": ("s", "time of the first target detection"),
    "rejected_forged": ("count", "messages with a bad authentication tag"),
    "rejected_malformed": ("count", "malformed messages dropped"),
    "rejected_replayed": ("count", "replayed or stale messages ignored"),
    "retransmissions": ("count", "decision re-broadcasts"),
    "acks": ("count", "acknowledgements sent"),
    "reports": ("count", "local events reported to the decision maker"),
    "stale_decisions": ("count", "decisions older than the replica history"),
    "repair_give_ups": ("count", "decisions whose repair was abandoned"),
    "checksum_mismatches": ("count", "replica checksums that disagreed"),
    "min_separation_t_s": ("s", "time of min_separation_m"),
    "decision_lead_max_s": ("s", "largest lead a decision was stamped ahead by (lead_s)"),
    "decisions_applied_on_time": ("count", "(decision, vehicle) pairs applied at the stamp"),
    "decisions_applied_by_replay": ("count", "(decision, vehicle) pairs applied by rewinding"),
    "vehicles_back": (
        "count",
        "returns into the team: vehicles declared lost, heard again and declared back",
    ),
}
CRITERION_SYNTAX = (
    "'>= X', '<= X', '== X', '> X', '< X' (X a finite number, true or false) or 'A..B' "
    "(A <= value <= B)"
)
WALL_CLOCK_KEYS = ("wall_s", "realtime_factor")
#: decisions.json names a replica's answer for what happened to the decision: it arrived
#: before its stamp ("on time"), after it (the replica rewound and "replayed" it), or after
#: the replica's history horizon ("too late"; the replica may diverge).
APPLY_STATUS = {"pending": "on time", "replayed": "replayed", "stale": "too late"}
BASELINE_RATE_HZ = 10.0

_CRIT = re.compile(r"^\s*(>=|<=|==|>|<)\s*([-+0-9.eE]+|true|false)\s*$")
_RANGE = re.compile(r"^\s*([-+0-9.eE]+)\s*\.\.\s*([-+0-9.eE]+)\s*$")


def metric_docs() -> dict[str, tuple[str, str]]:
    """(unit, meaning) of every metric name a criterion may use."""
    return {k: METRIC_DOCS.get(k, ("", "")) for k in METRIC_KEYS + EXTRA_KEYS}


def _number(raw: str, text: str) -> float:
    try:
        val = float(raw)
    except ValueError:
        val = math.nan
    if not math.isfinite(val):
        raise ValueError(f"bad criterion {text!r}: {raw!r} is not a finite number")
    return val


def parse_criterion(text: str):
    """``">= 0.5"``, ``"<= 2"``, ``"== 0"``, ``"1.8..2.2"`` -> predicate; ValueError if bad."""
    m = _RANGE.match(text)
    if m:
        lo, hi = _number(m.group(1), text), _number(m.group(2), text)
        if lo > hi:
            raise ValueError(f"bad criterion {text!r}: the range is empty ({lo:g} > {hi:g})")
        return lambda v: v is not None and lo <= v <= hi
    m = _CRIT.match(text)
    if not m:
        raise ValueError(f"bad criterion {text!r} (use {CRITERION_SYNTAX})")
    op, raw = m.group(1), m.group(2)
    val = {"true": 1.0, "false": 0.0}.get(raw)
    val = _number(raw, text) if val is None else val
    ops = {
        ">=": lambda v: v >= val,
        "<=": lambda v: v <= val,
        "==": lambda v: v == val,
        ">": lambda v: v > val,
        "<": lambda v: v < val,
    }
    f = ops[op]
    return lambda v: v is not None and bool(f(float(v)))


def check_criterion(name: str, text: str) -> str | None:
    """What is wrong with the criterion ``name: text`` (None if it can be used)."""
    import difflib

    known = METRIC_KEYS + EXTRA_KEYS
    if name not in known:
        close = difflib.get_close_matches(name, known, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else " (see `refswarm schema`)"
        return f"unknown metric {name!r}{hint}"
    try:
        parse_criterion(text)
    except ValueError as exc:
        return str(exc)
    return None


def canonical(result: RunResult) -> tuple[Replica, list]:
    """Replay the complete decision log from tick 0 with unbounded history."""
    scn = result.scenario
    return canonical_replica(scn.plan, scn.n_ticks, scn.vehicles)


def canonical_replica(plan, n_ticks: int, vehicles) -> tuple[Replica, list]:
    """The canonical replica ``X*`` of a run of ``n_ticks``: every decision the ``vehicles``
    hold or issued, replayed from tick 0 with unbounded history; and those decisions, in
    their total order."""
    decisions = {}
    for v in vehicles:
        for d in v.replica.log:
            decisions[d.key] = d
        for d in v.issued:
            decisions[d.key] = d
    rep = Replica(plan, horizon_ticks=n_ticks + 1)
    for d in sorted(decisions.values(), key=lambda d: d.order):
        rep.insert(d)
    rep.advance_to(n_ticks)
    return rep, sorted(decisions.values(), key=lambda d: d.order)


def _num(x):
    if x is None:
        return None
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    x = float(x)
    return x if math.isfinite(x) else None


def compute_metrics(result: RunResult) -> tuple[dict, dict]:
    """All metrics, plus the per-decision apply log."""
    scn = result.scenario
    plan = scn.plan
    dt = plan.dt
    d = plan.dim
    rec, mon = result.recorder, result.monitor
    vs = scn.vehicles
    duration = scn.n_ticks * dt
    canon, decisions = canonical(result)
    lost = [v for v in vs if v.lost]
    live = [v for v in vs if not v.lost]
    # ---- replica agreement (full stored states, every live vehicle)
    div = 0.0
    identical = True
    for v in live:
        rep = v.replica
        k0 = max(0, rep.k - rep.H)
        mine = rep.history(k0, rep.k)
        ref = canon.history(k0, rep.k)
        if not np.array_equal(mine, ref):
            identical = False
            div = max(div, float(np.max(np.abs(mine[..., :d] - ref[..., :d]))))
    # ---- transient discrepancy as lived (views) and tracking discrepancy D_trk
    ticks = np.array(rec.ticks)
    canon_pos = np.array([canon.state_at(int(k))[:, :d] for k in ticks])
    views = np.array(rec.views)  # (s, veh, n, d)
    alive = np.array(rec.alive)  # (s, veh)
    dv = np.linalg.norm(views - canon_pos[:, None, :, :], axis=-1).max(axis=-1)  # (s, veh)
    dv = np.where(alive, dv, 0.0)
    transient = float(dv.max()) if dv.size else 0.0
    sp = np.array(rec.setpoint)  # (s, n, d)
    dtrk = np.where(alive, np.linalg.norm(sp - canon_pos, axis=-1), 0.0).max(axis=1)
    sample_dt = scn.mission.record_every * dt
    over = dtrk > 0.1
    trk_time = float(over[1:].sum() * sample_dt)
    trk_end = float(ticks[np.flatnonzero(over)[-1]] * dt) if over.any() else 0.0
    # ---- decisions: delivery and latency
    undelivered = 0
    latency = 0.0
    lead_max = 0.0
    on_time_total = 0
    replayed_total = 0
    apply_log = []
    for dec in decisions:
        entry = {
            "issuer": dec.issuer,
            "seq": dec.seq,
            "task": dec.task,
            "stamp_tick": dec.tick,
            "stamp_s": dec.tick * dt,
            "ref": dec.ref,
            "sent_s": None,
            "point": list(dec.point) if dec.point is not None else None,
            "vehicles": list(dec.vehicles),
            "route": None if dec.route is None else [list(p) for p in dec.route.points],
            "lead_s": None,
            "on_time": 0,
            "replayed": 0,
            "applied": {},
        }
        for v in vs:
            recs = [r for r in v.applied if (r.issuer, r.seq) == dec.key]
            if recs and v.id == dec.issuer:
                entry["sent_s"] = recs[0].received * dt
            if recs:
                first = recs[0]
                entry["applied"][str(v.id)] = {
                    "received_s": first.received * dt,
                    "applied_s": max(first.received, dec.tick) * dt,
                    "status": APPLY_STATUS.get(first.status, first.status),
                    "copies": len(recs),
                }
                if v.id != dec.issuer:
                    latency = max(latency, (first.received - dec.tick) * dt)
                    # on time: held before its stamp took effect (no rewind needed)
                    if first.received <= dec.tick:
                        entry["on_time"] += 1
                    else:
                        entry["replayed"] += 1
            elif not v.lost:
                undelivered += 1
        if entry["sent_s"] is not None:
            entry["lead_s"] = dec.tick * dt - entry["sent_s"]
            lead_max = max(lead_max, entry["lead_s"])
        on_time_total += entry["on_time"]
        replayed_total += entry["replayed"]
        apply_log.append(entry)
    # ---- traffic
    stats = scn.transport.stats
    alive_time = []
    for v in vs:
        t_end = duration
        for k, ids in scn.failures.items():
            if v.id in ids:
                t_end = min(t_end, k * dt)
        alive_time.append(t_end)
    baseline = sum(int(math.floor(t * BASELINE_RATE_HZ)) for t in alive_time) * state_message_size(
        d
    )
    comm = stats.bytes
    chan = [v.channel.counters for v in vs]
    # ---- targets
    identified = 0
    for tg, spec in zip(scn.targets, scn.mission.targets, strict=True):
        close = np.sum(mon.target_min[tg.index] <= tg.identification_radius)
        if close >= spec.investigators:
            identified += 1
    # ---- final offsets and speeds
    last_actual = rec.actual[-1][:, :d]
    last_des = rec.desired[-1]
    alive_last = rec.alive[-1]
    off = np.linalg.norm(last_actual - last_des, axis=1)
    final_offset = float(off[alive_last].max()) if alive_last.any() else None
    speeds = np.linalg.norm(canon._hist[: scn.n_ticks + 1, :, d:], axis=-1)
    metrics = {
        "duration_s": duration,
        "wall_s": result.wall_s,
        "realtime_factor": duration / result.wall_s if result.wall_s > 0 else None,
        "vehicles": len(vs),
        "vehicles_lost": len(lost),
        "min_separation_m": mon.min_sep,
        "collisions": mon.collisions,
        "min_obstacle_clearance_m": mon.min_clear if plan.obstacles.shape[0] else None,
        "tracking_rms_m": math.sqrt(mon.track_sq / max(mon.track_count, 1)),
        "targets_identified": identified,
        "decisions": len(decisions),
        "decision_latency_max_s": latency,
        "replica_divergence_max_m": div,
        "comm_bytes": comm,
        "comm_messages": stats.messages,
        "baseline_broadcast_bytes": baseline,
        "saturation_violations": int(sum(v.mover.saturation_violations for v in vs)),
        # extras
        "bandwidth_saving": baseline / max(comm, 1),
        "replicas_bit_identical": identical,
        "replica_divergence_transient_max_m": transient,
        "tracking_transient_s": trk_time,
        "tracking_transient_end_s": trk_end,
        "decisions_undelivered": undelivered,
        "final_min_separation_m": mon.final_sep,
        "final_max_desired_offset_m": final_offset,
        "max_reference_speed_mps": float(speeds.max()),
        "first_detection_s": mon.first_detection_s,
        "rejected_forged": sum(c.rejected_forged for c in chan),
        "rejected_malformed": sum(c.rejected_malformed for c in chan),
        "rejected_replayed": sum(c.rejected_replayed for c in chan),
        "retransmissions": sum(c.retransmissions for c in chan),
        "acks": sum(c.acks_sent for c in chan),
        "reports": sum(len(v.reports_sent) for v in vs),
        "stale_decisions": sum(v.replica.stale for v in vs),
        "repair_give_ups": sum(c.give_ups for c in chan),
        "checksum_mismatches": sum(v.checksum_mismatches for v in vs),
        "min_separation_t_s": mon.min_sep_t,
        "decision_lead_max_s": lead_max,
        "decisions_applied_on_time": on_time_total,
        "decisions_applied_by_replay": replayed_total,
        "vehicles_back": len(canon.rejoins),
    }
    return {k: _num(v) for k, v in metrics.items()}, {"decisions": apply_log}


def score(result: RunResult) -> tuple[dict, dict]:
    """``score.json`` content (DESIGN.md) and the decision log."""
    metrics, log = compute_metrics(result)
    crits = {}
    for name, text in result.scenario.mission.criteria.items():
        pred = parse_criterion(text)
        value = metrics.get(name)
        crits[name] = {"value": value, "limit": text, "passed": bool(pred(value))}
    passed = all(c["passed"] for c in crits.values())
    frac = sum(c["passed"] for c in crits.values()) / len(crits) if crits else 1.0
    out = {
        "mission": result.scenario.mission.name,
        "seed": result.scenario.seed,
        "passed": passed,
        "score": round(100.0 * frac, 3),
        "criteria": crits,
        "metrics": metrics,
    }
    return out, log


__all__ = [
    "CRITERION_SYNTAX",
    "EXTRA_KEYS",
    "LINK_COUNTERS",
    "METRIC_DOCS",
    "METRIC_KEYS",
    "SUMMARY_METRICS",
    "TRAFFIC_METRICS",
    "WALL_CLOCK_KEYS",
    "canonical",
    "canonical_replica",
    "check_criterion",
    "compute_metrics",
    "metric_docs",
    "parse_criterion",
    "score",
]
