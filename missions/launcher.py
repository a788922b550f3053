"""The process launcher: one ``refswarm vehicle`` process per vehicle, a lockstep clock over Zenoh.

``run_processes`` opens an embedded Zenoh router on loopback (or uses ``connect``), starts the
vehicle processes (the team key travels in their environment, never on a command line),
waits until every vehicle has said ``ready`` and then drives the clock:

* **lockstep** (default): publish ``clock {to: K, counts, lost}``; every live vehicle runs
  to ``K`` and answers on ``truth/<id>`` then ``ack/<id>``.  A batch is never longer than the
  shortest link delay in ticks (nothing a vehicle sends inside a batch is due inside it) nor
  than :data:`MAX_BATCH_S`; vehicles exchange decisions only, never state, so the clock costs
  one round trip per batch.  When the shortest delay is shorter than
  :data:`SPECULATIVE_BATCH` ticks (delay 0: one tick), batches are *speculative*: every
  vehicle checkpoints itself, runs the long batch holding its sends back and reports its
  first send tick; if nothing sent is due inside the batch the launcher commits it (the held
  sends go out), otherwise every vehicle rolls back and re-runs up to just after the first
  send.  Either way the result is the one of tick-by-tick lockstep, bit for bit.
* **real time**: the same messages, the clock paced by the wall clock (``to`` is the tick of
  *now*), the vehicles do not wait for each other's messages (link delay is real waiting).

Faults: a vehicle whose liveliness token disappears (killed: at once; frozen: after the
lease, about 1 s) or whose process exits is declared lost at the batch's tick; the clock stops
waiting for it, the next ``clock`` tells the others (a presence change, as in-process), and
its process is killed.  A scheduled failure (mission ``failures``) is reported by the vehicle
itself in its ack.  The ground truth on ``truth/<id>`` feeds the same monitor and recorder as
the in-process runner (:func:`refswarm.missions.runner.observe` / :func:`refswarm.missions.runner.record`), and
the vehicles' final summaries the same scoring.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from refswarm.comms.transport import TrafficStats
from refswarm.missions.build import Overrides, build
from refswarm.missions.loader import load
from refswarm.missions.records import VehicleRecord
from refswarm.missions.runner import Monitor, Recorder, RunResult, observe, record, tail_start
from refswarm.missions.vehicle_process import KEY_ENV, team_key
from refswarm.missions.wire import WireError, pack, unpack, wire_key

MAX_BATCH_S = 0.5
#: Speculative batch (ticks) when the shortest link delay is shorter: run it with the sends
#: held back, commit if nothing sent is due inside it, else roll back and re-run.
SPECULATIVE_BATCH = 50
REALTIME_BATCH_S = 0.02


class LaunchError(RuntimeError):
    """The team could not be started or driven (message says which vehicle and why)."""


@dataclass
class LaunchOptions:
    connect: str | None = None  # tcp/HOST:PORT of an existing router; None: embedded router
    listen: str | None = None  # where the embedded router listens (default: free loopback)
    realtime: bool = False
    external: tuple[int, ...] = ()  # vehicles started by hand (not by this launcher)
    run_id: str | None = None
    key: bytes | None = None
    start_timeout_s: float = 60.0
    answer_timeout_s: float = 30.0
    log_dir: Path | None = None
    python: str = sys.executable
    extra_args: dict[int, list[str]] = field(default_factory=dict)  # tests: bad arguments


def batch_ticks(links, ids, dt: float, realtime: bool) -> int:
    """Longest batch such that nothing sent inside it is due inside it."""
    d_min = None
    for s in ids:
        for t in ids:
            if s != t:
                d = max(1, math.ceil(links.link(s, t).params.delay_s / dt - 1e-9))
                d_min = d if d_min is None else min(d_min, d)
    cap = max(1, int(round((REALTIME_BATCH_S if realtime else MAX_BATCH_S) / dt)))
    return max(1, min(d_min or cap, cap))


def vehicle_command(
    python: str, mission: str, vid: int, connect: str, run_id: str, ov: Overrides, realtime: bool
) -> list[str]:
    """The ``refswarm vehicle`` command line of vehicle ``vid``.

    The ``refswarm`` script installed beside ``python`` when there is one (so ``ps`` shows
    ``refswarm vehicle ...``), else ``python -m refswarm``."""
    script = Path(python).parent / "refswarm"
    head = [str(script)] if os.access(script, os.X_OK) else [python, "-m", "refswarm"]
    cmd = [*head, "vehicle", str(mission), "--id", str(vid)]
    cmd += ["--connect", connect, "--run-id", run_id]
    for flag, val in (
        ("--seed", ov.seed),
        ("--delay", ov.delay_s),
        ("--jitter", ov.jitter_s),
        ("--loss", ov.loss),
        ("--duration", ov.duration_s),
    ):
        if val is not None:
            cmd += [flag, val if isinstance(val, str) else repr(val)]
    if realtime:
        cmd.append("--realtime")
    return cmd


class _Team:
    """The launcher's side of the run: processes, inboxes, liveliness."""

    def __init__(self) -> None:
        self.procs: dict[int, subprocess.Popen] = {}
        self.logs: dict[int, Path] = {}
        self.alive_events: list[tuple[str, bool]] = []
        self.lock = threading.Lock()

    def on_alive(self, name: str, alive: bool) -> None:
        with self.lock:
            self.alive_events.append((name, alive))

    def take_alive(self) -> list[tuple[str, bool]]:
        with self.lock:
            ev, self.alive_events = self.alive_events, []
        return ev

    def log_tail(self, vid: int) -> str:
        p = self.logs.get(vid)
        if p is None or not p.exists():
            return ""
        lines = [ln for ln in p.read_text(errors="replace").splitlines() if ln.strip()]
        return lines[-1] if lines else ""

    def stop_all(self, grace_s: float = 1.0) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                try:
                    proc.send_signal(signal.SIGTERM)
                except ProcessLookupError:
                    pass
        end = time.monotonic() + grace_s
        for proc in self.procs.values():
            try:
                proc.wait(max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)


def run_processes(
    mission_path: str | Path,
    ov: Overrides | None = None,
    opts: LaunchOptions | None = None,
    progress=None,
    on_started=None,
) -> tuple[RunResult, dict]:
    """Run a mission with one process per vehicle over Zenoh.

    Returns the :class:`RunResult` (with :class:`refswarm.missions.records.VehicleRecord` vehicles)
    and transport figures for ``score.json``.  ``progress(k, n_ticks, wall_s, info)`` is
    called after each batch; ``on_started(team)`` once every vehicle is ready (tests use it
    to inject faults).  A SIGINT/SIGTERM ends the run early: the result holds what was
    recorded, ``transport["interrupted"]`` is True, and every process started is gone.
    """
    from refswarm.comms.zenoh_session import EmbeddedRouter, ZenohBus

    ov = ov or Overrides()
    opts = opts or LaunchOptions()
    # The embedded router shares Zenoh's threads with this process's callbacks, which need
    # the GIL: a short switch interval keeps routing from waiting on the clock loop.
    switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    mission, lines, _ = load(mission_path)
    scn = build(mission, lines, str(mission_path), ov, only=set())
    ids = scn.plan.ids
    if opts.key is not None:
        key = opts.key
    elif os.environ.get(KEY_ENV):
        key = team_key(os.environ[KEY_ENV])
    else:
        key = secrets.token_bytes(32)
    wkey = wire_key(key)
    run_id = opts.run_id or f"{scn.run_id}-{secrets.token_hex(4)}"
    dt = scn.plan.dt
    L = batch_ticks(scn.links, ids, dt, opts.realtime)
    n = scn.n_ticks
    d = scn.plan.dim
    records = {vid: VehicleRecord(vid, scn.plan.index[vid]) for vid in ids}
    mon = Monitor(len(ids), len(scn.targets), mission.safety_distance_m)
    rec = Recorder()
    tail_from = tail_start(scn)
    team = _Team()
    interrupted = False
    router = None
    bus = None
    old_handlers = {}

    def on_signal(signum, frame):
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM,):
            old_handlers[sig] = signal.signal(sig, on_signal)
    figures: dict = {"kind": "zenoh", "realtime": opts.realtime, "batch_ticks": L, "run_id": run_id}
    lost_at: dict[int, int] = {}
    clock_stats: dict = {}
    k = 0
    t_start = time.perf_counter()
    wall = 0.0
    try:
        if opts.connect:
            endpoint = opts.connect
        else:
            try:
                router = EmbeddedRouter(opts.listen)
            except RuntimeError as exc:
                raise LaunchError(str(exc)) from None
            endpoint = router.endpoint
            if endpoint.startswith("tcp/0.0.0.0:"):
                endpoint = "tcp/127.0.0.1:" + endpoint.rsplit(":", 1)[1]
        figures["router"] = endpoint
        try:
            bus = ZenohBus(run_id, connect=[endpoint])
        except Exception as exc:  # noqa: BLE001 - zenoh raises ZError
            raise LaunchError(
                f"cannot connect to the Zenoh router {endpoint} (is it running?): "
                f"{str(exc).split('!')[0]}"
            ) from None
        acks = bus.subscribe("ack/*")
        truths = acks  # one inbox: woken by either
        bus.subscribe("truth/*", acks)
        bus.watch_alive(team.on_alive)
        bus.declare_alive("launcher")
        env = dict(os.environ)
        env[KEY_ENV] = key.hex()
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        log_dir = opts.log_dir
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
        for vid in ids:
            if vid in opts.external:
                continue
            cmd = vehicle_command(
                opts.python, str(mission_path), vid, endpoint, run_id, ov, opts.realtime
            )
            cmd += opts.extra_args.get(vid, [])
            if log_dir is not None:
                team.logs[vid] = log_dir / f"vehicle-{vid}.log"
                out = open(team.logs[vid], "w")  # noqa: SIM115 - closed with the process
            else:
                out = subprocess.DEVNULL
            team.procs[vid] = subprocess.Popen(
                cmd,
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                cwd=os.getcwd(),
            )
            if out is not subprocess.DEVNULL:
                out.close()
        if opts.external:
            ext = vehicle_command(
                "refswarm", str(mission_path), 0, endpoint, run_id, ov, opts.realtime
            )[2:]
            ext[0] = "refswarm"
            print(
                f"refswarm: waiting for vehicles {list(opts.external)}; start each with\n  "
                f"{KEY_ENV}=<team key> "
                + " ".join(ext).replace("--id 0", "--id <ID>")
                + "\n  (from another machine: --connect tcp/<this host's address>:PORT)",
                file=sys.stderr,
            )
        # ---------------------------------------------------------------- join
        rows = {}
        samples = {}
        published = {vid: 0 for vid in ids}
        ready: set[int] = set()
        deadline = time.monotonic() + opts.start_timeout_s
        while len(ready) < len(ids):
            for vid, proc in team.procs.items():
                if vid not in ready and proc.poll() is not None:
                    tail = team.log_tail(vid)
                    raise LaunchError(
                        f"vehicle {vid} exited with code {proc.returncode} before joining the "
                        f"team" + (f": {tail}" if tail else "")
                    )
            if time.monotonic() > deadline:
                missing = sorted(set(ids) - ready)
                raise LaunchError(
                    f"vehicles {missing} did not join within {opts.start_timeout_s:.0f} s "
                    f"(router {endpoint})"
                )
            acks.wait(0.1)
            for item in acks.drain():
                try:
                    head, arr = unpack(wkey, item.payload)
                except WireError:
                    continue
                if head.get("type") == "ready" and head["id"] in records:
                    ready.add(head["id"])
                    rows[head["id"]] = np.array(arr["row"][0])
                    samples[head["id"]] = np.array(arr["sample"][0])
        team.take_alive()
        observe(scn, mon, 0, tail_from, np.array([rows[v] for v in ids]))
        record(rec, 0, np.array([samples[v] for v in ids]), len(ids), d)
        if log_dir is not None:
            (log_dir / "team.json").write_text(
                json.dumps(
                    {
                        "run_id": run_id,
                        "router": endpoint,
                        "pids": {str(v): p.pid for v, p in team.procs.items()},
                        "batch_ticks": L,
                    },
                    indent=2,
                )
                + "\n"
            )
        if on_started is not None:
            on_started(team)
        # ---------------------------------------------------------------- clock
        t_start = time.perf_counter()
        t0_wall = time.monotonic()
        dead: set[int] = set()
        announce: list[list[int]] = []
        left: set[int] = set()
        truth_buf: dict[int, dict[int, tuple]] = {vid: {} for vid in ids}
        spec_len = SPECULATIVE_BATCH if (L < SPECULATIVE_BATCH and not opts.realtime) else 0
        batch = 0
        rollback = False
        rerun_to: int | None = None
        stats = {"batches": 0, "speculative": 0, "rolled_back": 0}
        while k < n:
            batch += 1
            spec = bool(spec_len) and rerun_to is None
            if spec:
                K = min(k + spec_len, n)
            elif rerun_to is not None:
                K, rerun_to = min(rerun_to, n), None
            else:
                K = min(k + L, n)
            stats["batches"] += 1
            stats["speculative"] += int(spec)
            if opts.realtime:
                due = t0_wall + K * dt
                pause = due - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
            bus.put(
                "clock",
                pack(
                    wkey,
                    {
                        "type": "tick",
                        "to": K,
                        "counts": {str(v): published[v] for v in ids},
                        "lost": announce,
                        "batch": batch,
                        "spec": spec,
                        "rollback": rollback,
                    },
                ),
            )
            announce = []
            rollback = False
            acked: dict[int, dict] = {}
            waiting = {v for v in ids if v not in dead}
            got_truth: set[int] = set()
            last_progress = time.monotonic()
            while waiting or (got_truth | dead) != set(ids):
                for name, alive in team.take_alive():
                    if not alive and name.isdigit() and int(name) in records:
                        vid = int(name)
                        if vid not in dead:
                            dead.add(vid)
                            waiting.discard(vid)
                            lost_at[vid] = K
                            if vid not in left:
                                announce.append([vid, K])
                for vid, proc in team.procs.items():
                    if vid not in dead and proc.poll() is not None:
                        dead.add(vid)
                        waiting.discard(vid)
                        lost_at[vid] = K
                        if vid not in left:
                            announce.append([vid, K])
                for item in acks.drain():
                    try:
                        head, arr = unpack(wkey, item.payload)
                    except WireError:
                        continue
                    vid = head.get("id")
                    if vid not in records:
                        continue
                    if head.get("type") == "truth":
                        if head.get("batch") == batch:
                            truth_buf[vid][K] = (arr, head)
                        continue
                    if head.get("type") != "ack" or head.get("batch") != batch:
                        continue
                    acked[vid] = head
                    waiting.discard(vid)
                    last_progress = time.monotonic()
                for vid in ids:
                    if vid not in dead and K in truth_buf[vid]:
                        got_truth.add(vid)
                if not waiting and (got_truth | dead) == set(ids):
                    break
                if time.monotonic() - last_progress > opts.answer_timeout_s:
                    raise LaunchError(
                        f"vehicles {sorted(waiting)} did not answer the clock at tick {K} "
                        f"within {opts.answer_timeout_s:.0f} s"
                    )
                acks.wait(0.02)
            for vid in dead:
                proc = team.procs.get(vid)
                if proc is not None and proc.poll() is None:
                    proc.kill()  # frozen: it was declared lost, it must not come back
            if spec:
                firsts = [a["first_send"] for a in acked.values() if a["first_send"] is not None]
                if firsts and min(firsts) + L < K:
                    # something sent inside the batch is due inside it: roll back, re-run
                    # safely up to just after the first send (nothing earlier was sent)
                    rollback = True
                    rerun_to = max(min(firsts) + 1, k + 1)
                    stats["rolled_back"] += 1
                    for vid in ids:
                        truth_buf[vid].pop(K, None)
                    continue
            for vid, head in acked.items():
                published[vid] = int(head["published"])
                if head.get("left") is not None and vid not in left:
                    left.add(vid)
                    announce.append([vid, int(head["left"])])
            # ---- ground truth of ticks k+1 .. K
            per = {}
            for vid in ids:
                if vid in dead and K not in truth_buf[vid]:
                    r = rows[vid].copy()
                    r[2 * d] = 0.0
                    per[vid] = (np.repeat(r[None], K - k, axis=0), None, None)
                    s = samples[vid].copy()
                    s[5 * d] = 0.0
                    samples[vid] = s
                    rows[vid] = r
                    continue
                arr, _ = truth_buf[vid].pop(K)
                per[vid] = (arr["rows"], arr.get("samples"), arr.get("sample_ticks"))
                rows[vid] = np.array(arr["rows"][-1])
            every = mission.record_every
            for j, tick in enumerate(range(k + 1, K + 1)):
                observe(scn, mon, tick, tail_from, np.array([per[v][0][j] for v in ids]))
                if tick % every == 0 or tick == n:
                    srows = []
                    for vid in ids:
                        _, sm, st = per[vid]
                        if sm is None:
                            srows.append(samples[vid])
                        else:
                            idx = int(np.flatnonzero(st == tick)[0])
                            samples[vid] = np.array(sm[idx])
                            srows.append(samples[vid])
                    record(rec, tick, np.array(srows), len(ids), d)
            k = K
            if progress is not None:
                progress(
                    k, n, time.perf_counter() - t_start, {"published": sum(published.values())}
                )
        wall = time.perf_counter() - t_start
        clock_stats.update(stats)
        # ---------------------------------------------------------------- summaries
        bus.put("clock", pack(wkey, {"type": "stop"}))
        expect = {v for v in ids if v not in dead}
        deadline = time.monotonic() + 30.0
        while expect and time.monotonic() < deadline:
            truths.wait(0.1)
            for item in truths.drain():
                try:
                    head, arr = unpack(wkey, item.payload)
                except WireError:
                    continue
                vid = head.get("id")
                if head.get("type") == "summary" and vid in expect:
                    records[vid].load(head, arr)
                    expect.discard(vid)
        bus.put("clock", pack(wkey, {"type": "bye"}))
        if expect:
            raise LaunchError(f"vehicles {sorted(expect)} sent no summary")
        for vid in dead:
            records[vid].crashed = True
    except KeyboardInterrupt:
        interrupted = True
        wall = time.perf_counter() - t_start
    finally:
        team.stop_all()
        if bus is not None:
            bus.close()
        if router is not None:
            router.close()
        for sig, h in old_handlers.items():
            signal.signal(sig, h)
        sys.setswitchinterval(switch)
    for vid, K in lost_at.items():
        if vid not in scn.failures.get(K, []):
            scn.failures.setdefault(K, []).append(vid)
    if interrupted:
        scn.n_ticks = k
    scn.vehicles = [records[v] for v in ids]
    totals = TrafficStats()
    frame_bytes = 0
    lat: dict[str, list[float]] = {}
    for r in scn.vehicles:
        totals.bytes += r.stats["bytes"]
        totals.messages += r.stats["messages"]
        frame_bytes += r.endpoint.get("frame_bytes", 0)
        for kind, vals in r.endpoint.get("latencies_s", {}).items():
            lat.setdefault(kind, []).extend(vals)
    scn.transport = SimpleNamespace(stats=totals)
    figures.update(
        {
            "clock": clock_stats,
            "interrupted": interrupted,
            "vehicles_crashed": sorted(lost_at),
            "frame_bytes": frame_bytes,
            "handed_to_zenoh_bytes": totals.bytes + frame_bytes,
            "late_in_lockstep": sum(r.endpoint.get("late_in_lockstep", 0) for r in scn.vehicles),
            "wait_timeouts": sum(r.endpoint.get("wait_timeouts", 0) for r in scn.vehicles),
            "delivery_latency_s": {
                kind: {
                    "count": len(v),
                    "p50": float(np.percentile(v, 50)),
                    "p99": float(np.percentile(v, 99)),
                    "max": float(np.max(v)),
                }
                for kind, v in sorted(lat.items())
                if v
            },
        }
    )
    return RunResult(scn, rec, mon, wall), figures


__all__ = ["LaunchError", "LaunchOptions", "batch_ticks", "run_processes", "vehicle_command"]
