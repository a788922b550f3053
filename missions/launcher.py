"""The process launcher: one ``refswarm vehicle`` process per vehicle, a lockstep clock over Zenoh.

``run_processes`` opens an embedded Zenoh router on loopback (or uses ``connect``), starts the
vehicle processes (the team key travels in their environment, never on a command line; on
Linux forked from one fork server that has imported their modules once,
:mod:`refswarm.missions.vehicle_server`, else each its own ``refswarm vehicle``), waits until
every vehicle has said ``ready`` and then drives the clock:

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

Faults (docs/control-plane.md): a vehicle is declared lost at the batch's tick when its
process exits (the launcher sees it at once), or when it misses the batch's deadline.  In
lockstep a slow vehicle is waiting its turn, so the deadline adapts to load:

    D = max(DEADLINE_MIN_S, DEADLINE_FACTOR * T),  T = the longer of the slowest complete
    answer of the last RECENT_BATCHES batches and the time the other vehicles took in this one,

and a locally started vehicle whose process has used CPU within the last D seconds (it is
computing, not frozen) gets until ``max(answer_timeout_s, 3 D)``.  Time during which the
launcher itself did not run (a gap of more than :data:`STALL_S` between two looks at the
answers) does not count, and a missed deadline is confirmed by :data:`CONFIRM_S` more (the
answers queued meanwhile come in): a starved launcher once declared all 64 vehicles of a
run lost at once.  ``--realtime`` uses the
same rule: its lease is D (at least :data:`DEADLINE_MIN_S` after the clock message; a 1 s
lease killed vehicles that a loaded machine had merely slowed down).  Liveliness tokens decide
nothing (a foreign session can declare them).  The clock stops waiting for a lost vehicle, the next ``clock``
tells the others (a presence change, as in-process), and its process is killed.  A scheduled
failure (mission ``failures``) is reported by the vehicle itself in its ack.  The ground
truth on ``truth/<id>`` feeds the same monitor and recorder as the in-process runner
(:func:`refswarm.missions.runner.observe` / :func:`refswarm.missions.runner.record`), and the
vehicles' final summaries the same scoring.

Every control message is authenticated, bound to the run and numbered
(:mod:`refswarm.missions.wire`); rejections are counted per channel in
``score.json["transport"]["control_rejections"]``.  With the embedded router, Zenoh's own
user/password authentication and access control (:mod:`refswarm.comms.zenoh_security`) refuse
any session without the run's credentials.  The launcher beats on ``beat`` every
:data:`refswarm.missions.lifetime.BEAT_S`; its vehicles leave when the beat stops.

SIGINT / SIGTERM only set a flag; the run then lets the batch under way finish (at most
:data:`INTERRUPT_GRACE_S`), asks every vehicle for its summary (at most
:data:`INTERRUPT_COLLECT_S`), stops every process and returns what it has: metrics it could
not collect are ``null`` in score.json (:func:`mark_uncollected`).  The flag-only handlers
stay installed after an interrupted run, so that a second Ctrl-C cannot cut the writing of
the results short.
"""

from __future__ import annotations

import contextlib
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
from refswarm.missions.lifetime import BEAT_S, PARENT_ENV, death_signal_preexec, start_timeout
from refswarm.missions.loader import load
from refswarm.missions.records import VehicleRecord
from refswarm.missions.reproduce.output import replacing
from refswarm.missions.runner import Monitor, Recorder, RunResult, observe, record, tail_start
from refswarm.missions.scoring import SUMMARY_METRICS, TRAFFIC_METRICS, canonical_replica
from refswarm.missions.vehicle_process import KEY_ENV, team_key
from refswarm.missions.vehicle_server import ForkedVehicle, VehicleServer, spawn_mode
from refswarm.missions.wire import ControlReceiver, ControlSender, Rejections, wire_key

MAX_BATCH_S = 0.5
#: Speculative batch (ticks) when the shortest link delay is shorter: run it with the sends
#: held back, commit if nothing sent is due inside it, else roll back and re-run.
SPECULATIVE_BATCH = 50
REALTIME_BATCH_S = 0.02
#: Lockstep deadline D = max(DEADLINE_MIN_S, DEADLINE_FACTOR * T) (see the module docstring).
DEADLINE_MIN_S = 2.0
DEADLINE_FACTOR = 4.0
RECENT_BATCHES = 20
#: A look at the answers later than this after the previous one means this process was not
#: running (a loaded machine); that time does not count against the vehicles' deadline.
STALL_S = 0.25
#: A missed deadline is confirmed by one more wait this long before a vehicle is declared
#: lost (as a vehicle confirms its launcher's silence).
CONFIRM_S = 0.5
#: After SIGINT / SIGTERM, how long the launcher waits for the vehicles' summaries.
INTERRUPT_COLLECT_S = 0.8
#: ... after letting the batch under way finish for up to this long (its ground truth and
#: the vehicles' summaries then describe the same tick).
INTERRUPT_GRACE_S = 0.4
#: How long the end of a run waits for the vehicles' summaries.
SUMMARY_TIMEOUT_S = 30.0
#: The ``stop`` is sent again this often to vehicles whose summary has not come.
STOP_AGAIN_S = 3.0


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
    #: Zenoh authentication + access control: None = on with the embedded router, off with
    #: ``connect`` (that router's configuration decides); True with ``connect``: present the
    #: run's credentials (a router configured by ``python -m refswarm.comms.zenoh_security``).
    zenoh_auth: bool | None = None
    start_timeout_s: float | None = None  # None: start_timeout(team size)
    answer_timeout_s: float = 30.0
    log_dir: Path | None = None
    python: str = sys.executable
    extra_args: dict[int, list[str]] = field(default_factory=dict)  # tests: bad arguments


def prepare_kernels(env: dict, out=sys.stderr) -> str:
    """Compile the kernels once, before any vehicle starts, so that no two vehicles compile
    (``docs/performance.md``): build the ahead-of-time module (printing "compiling kernels,
    once" the first time) and point the vehicles at it in ``env``; without a C toolchain,
    warm numba's cache instead, which the vehicles then load.  Returns "aot" or "jit"."""
    from refswarm.dynamics.compiled import AOT_AUTO, AOT_ENV, ensure_aot, warm_jit

    if env.get(AOT_ENV) and env[AOT_ENV] != AOT_AUTO:
        return "aot"
    built = ensure_aot(out=out)
    if built is not None:
        env[AOT_ENV] = str(built)
        return "aot"
    warm_jit()
    return "jit"


def prepare_designs(mission, dim: int, env: dict) -> int:
    """Solve every vehicle kind's LQR/CARE design (2.7) once, here, into the design cache the
    vehicles read (``REFSWARM_DESIGNS``, :func:`refswarm.agents.control.design.lqr_gain`), so
    that no vehicle process imports python-control and every vehicle gets the same bits.
    Builds one mover per distinct (kind, options); returns how many."""
    from refswarm.agents.control.design_cache import DESIGNS_ENV
    from refswarm.agents.vehicle_kinds import make_mover
    from refswarm.dynamics.compiled import default_dir

    directory = env.get(DESIGNS_ENV) or str(default_dir().parent / "designs")
    env[DESIGNS_ENV] = directory
    seen: set[tuple[str, str]] = set()
    before = os.environ.get(DESIGNS_ENV)
    os.environ[DESIGNS_ENV] = directory
    try:
        for v in mission.team.vehicles:
            kind = v.kind or mission.team.kind
            options = dict(mission.team.options)
            options.update(v.options or {})
            key = (kind, repr(sorted(options.items())))
            if kind == "ideal" or key in seen:
                continue
            seen.add(key)
            make_mover(kind, dim, np.zeros(dim), np.zeros(dim), options)
    finally:
        if before is None:
            os.environ.pop(DESIGNS_ENV, None)
        else:
            os.environ[DESIGNS_ENV] = before
    return len(seen)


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


def _fork_server(python: str, env: dict, run_id: str, log_dir: Path | None):
    """The vehicle fork server (:mod:`refswarm.missions.vehicle_server`) when the spawn mode
    is ``fork``; None (every vehicle its own interpreter) for ``exec`` or when the server
    does not start (said on stderr)."""
    if spawn_mode() != "fork":
        return None
    log = log_dir / "fork-server.log" if log_dir is not None else None
    try:
        return VehicleServer(python, env, run_id, log)
    except (RuntimeError, OSError) as exc:
        print(f"refswarm: {exc}; starting each vehicle as its own process", file=sys.stderr)
        return None


class _Team:
    """The launcher's side of the run: processes, inboxes, liveliness."""

    def __init__(self) -> None:
        self.procs: dict[int, subprocess.Popen | ForkedVehicle] = {}
        self.server: VehicleServer | None = None
        self.logs: dict[int, Path] = {}
        self.alive_events: list[tuple[str, bool]] = []
        self.link_drops: dict[str, list[float]] = {}  # name -> when its token went away
        self.lock = threading.Lock()

    def on_alive(self, name: str, alive: bool) -> None:
        with self.lock:
            self.alive_events.append((name, alive))
            if not alive:
                self.link_drops.setdefault(name, []).append(time.monotonic())

    def take_alive(self) -> list[tuple[str, bool]]:
        with self.lock:
            ev, self.alive_events = self.alive_events, []
        return ev

    def drops_of(self, vid: int, since: float, until: float | None = None) -> list[float]:
        """When vehicle ``vid``'s liveliness token went away in [since, until]: its Zenoh
        session lost its link to the router (or the process ended)."""
        with self.lock:
            times = list(self.link_drops.get(str(vid), ()))
        return [t for t in times if t >= since and (until is None or t <= until)]

    def log_tail(self, vid: int) -> str:
        p = self.logs.get(vid)
        if p is None or not p.exists():
            return ""
        lines = [ln for ln in p.read_text(errors="replace").splitlines() if ln.strip()]
        return lines[-1] if lines else ""

    def stop_all(self, grace_s: float = 1.0) -> None:
        try:
            self._stop_vehicles(grace_s)
        finally:
            if self.server is not None:
                self.server.close()

    def _stop_vehicles(self, grace_s: float) -> None:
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


class _Interrupted(Exception):
    """Raised by the launcher's own loops (never by a signal handler) once a signal came."""


class _Signals:
    """SIGINT / SIGTERM set a flag; a second signal changes nothing."""

    def __init__(self) -> None:
        self.flag = threading.Event()
        self.at = 0.0
        self._old: dict = {}

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._on_signal)

    def _on_signal(self, signum, frame) -> None:
        if not self.flag.is_set():
            self.at = time.monotonic()
            self.flag.set()

    def check(self, grace_s: float = 0.0) -> None:
        """Raise :class:`_Interrupted` once a signal came at least ``grace_s`` ago."""
        if self.flag.is_set() and time.monotonic() - self.at >= grace_s:
            raise _Interrupted

    def restore(self) -> None:
        for sig, h in self._old.items():
            signal.signal(sig, h)
        self._old.clear()


def _cpu_ticks(pid: int) -> int | None:
    """User + system CPU time of a process (clock ticks), None if it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[-1].split()
    return int(fields[11]) + int(fields[12])


class _Progress:
    """When each local vehicle process last used CPU (sampled at most every 0.25 s)."""

    def __init__(self, procs: dict[int, subprocess.Popen]) -> None:
        self.procs = procs
        self.cpu: dict[int, int | None] = {}
        self.busy_at: dict[int, float] = {}
        self.sampled = 0.0

    def start(self, now: float, live) -> None:
        """The reference CPU times at the start of a batch."""
        self.busy_at.clear()
        self.sampled = now
        self.cpu = {v: _cpu_ticks(p.pid) for v, p in self.procs.items() if v in live}

    def sample(self, now: float) -> None:
        if now - self.sampled < 0.25:
            return
        self.sampled = now
        for vid in list(self.cpu):
            c = _cpu_ticks(self.procs[vid].pid)
            if c is not None and self.cpu[vid] is not None and c != self.cpu[vid]:
                self.busy_at[vid] = now
            self.cpu[vid] = c

    def busy_within(self, vid: int, now: float, window: float) -> bool:
        return vid in self.procs and now - self.busy_at.get(vid, -math.inf) <= window


def mark_uncollected(sc: dict, log: dict, figures: dict) -> None:
    """A run whose live vehicles did not all send their summary (interrupted, or one never
    arrived): the metrics that need every summary are unknown (``null``), never a wrong
    number; an interrupted run whose vehicles ran past the last recorded tick: the traffic
    counters."""
    missing = figures.get("uncollected") or []
    ahead = figures.get("summaries_ahead") or []
    unknown = SUMMARY_METRICS if missing else TRAFFIC_METRICS if ahead else ()
    for name in unknown:
        if name in sc.get("metrics", {}):
            sc["metrics"][name] = None
    for name, c in sc.get("criteria", {}).items():
        if name in unknown:
            c["value"], c["passed"] = None, False
    if missing:
        log["uncollected_vehicles"] = list(missing)


def _trim_to(record: VehicleRecord, k: int) -> bool:
    """Cut a summary taken after tick ``k`` (an interrupted run) back to tick ``k``:
    replica history, decisions and apply records.  False if it holds no tick ``k``."""
    rep = record.replica
    if rep.k > k:
        if k < rep.k0:
            return False
        hist = rep.history(rep.k0, k)
        log = [dec for dec in rep.log if dec.tick <= k]
        record.replica = type(rep)(log, k, rep.H, rep.k0, hist, rep.stale)
    record.issued = [dec for dec in record.issued if dec.tick <= k]
    record.applied = [a for a in record.applied if a.received <= k]
    return True


def _control_figures(launcher: ControlReceiver, records: dict, alive_forged: int) -> dict:
    """Rejected control messages per channel (``None`` where a summary is missing)."""
    out = {ch: Rejections().as_dict() for ch in ("clock", "beat", "ack", "truth", "alive")}
    for ch, counts in launcher.report().items():
        out[ch] = counts
    out["alive"]["rejected_forged"] = alive_forged
    have = [r for r in records.values() if r.have_summary]
    if len(have) < len(records):
        out["clock"] = out["beat"] = None
        return out
    for ch in ("clock", "beat"):
        tot = Rejections()
        for r in have:
            tot.add(getattr(r, "control", {}).get(ch, {}))
        out[ch] = tot.as_dict()
    return out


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
    recorded and collected, ``transport["interrupted"]`` is True, ``transport["uncollected"]``
    lists the vehicles whose summary did not arrive, and every process started is gone.
    """
    from refswarm.comms.zenoh_security import (
        AUTH_ENV,
        RouterSecurity,
        credentials,
        tls_from_env,
    )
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
    security = None
    bus = None
    beat_stop = threading.Event()
    beat_thread = None
    signals = _Signals()
    signals.install()
    auth = opts.zenoh_auth if opts.zenoh_auth is not None else not opts.connect
    figures: dict = {
        "kind": "zenoh",
        "realtime": opts.realtime,
        "batch_ticks": L,
        "run_id": run_id,
        "zenoh_auth": bool(auth),
    }
    lost_at: dict[int, int] = {}
    lost_why: dict[int, str] = {}
    dead: set[int] = set()
    clock_stats: dict = {}
    recv = ControlReceiver(wkey, run_id)
    alive_seen: dict[str, int] = {}
    relinked: dict[str, int] = {}  # member -> links closed (and reopened) while the clock ran
    k = 0
    t_start = time.perf_counter()
    wall = 0.0
    clock_tx = None
    collecting = False
    ending = False
    try:
        listen = opts.listen
        tls = tls_from_env(listening=True) if (listen or "").startswith("tls/") else None
        if opts.connect:
            endpoint = opts.connect
        else:
            if auth:
                security = RouterSecurity(key, run_id, ids)
            try:
                router = EmbeddedRouter(
                    listen, security=security, tls=tls, short_slices=opts.realtime
                )
            except RuntimeError as exc:
                raise LaunchError(str(exc)) from None
            endpoint = router.endpoint
            if endpoint.split("/", 1)[1].startswith("0.0.0.0:"):
                endpoint = endpoint.split("/", 1)[0] + "/127.0.0.1:" + endpoint.rsplit(":", 1)[1]
        figures["router"] = endpoint
        try:
            bus = ZenohBus(
                run_id,
                connect=[endpoint],
                credentials=credentials(key, run_id, "launcher") if auth else None,
                tls=tls_from_env(listening=False) if endpoint.startswith("tls/") else None,
                short_slices=opts.realtime,
            )
        except Exception as exc:  # noqa: BLE001 - zenoh raises ZError
            raise LaunchError(
                f"cannot connect to the Zenoh router {endpoint} (is it running"
                f"{', and does it know this run' if auth else ''}?): "
                f"{str(exc).split('!')[0]}"
            ) from None
        clock_tx = ControlSender(wkey, run_id, lambda b: bus.put("clock", b))
        beat_tx = ControlSender(wkey, run_id, lambda b: bus.put("beat", b))

        def beat() -> None:
            while not beat_stop.wait(BEAT_S):
                beat_tx.send({"type": "beat"})

        acks = bus.subscribe("ack/*")
        truths = acks  # one inbox: woken by either
        bus.subscribe("truth/*", acks)
        bus.watch_alive(team.on_alive)
        bus.declare_alive("launcher")
        beat_thread = threading.Thread(target=beat, name="refswarm-beat", daemon=True)
        beat_thread.start()
        env = dict(os.environ)
        env[KEY_ENV] = key.hex()
        env[PARENT_ENV] = str(os.getpid())
        if auth:
            env[AUTH_ENV] = "1"
        else:
            env.pop(AUTH_ENV, None)
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        figures["kernels"] = prepare_kernels(env)
        figures["designs"] = prepare_designs(mission, d, env)
        t_spawn = time.monotonic()
        arm_death_signal = death_signal_preexec()
        log_dir = opts.log_dir
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
        local = [vid for vid in ids if vid not in opts.external]
        team.server = _fork_server(opts.python, env, run_id, log_dir) if local else None
        figures["spawn"] = "fork" if team.server is not None else "exec"
        for vid in local:
            cmd = vehicle_command(
                opts.python, str(mission_path), vid, endpoint, run_id, ov, opts.realtime
            )
            cmd += opts.extra_args.get(vid, [])
            if log_dir is not None:
                team.logs[vid] = log_dir / f"vehicle-{vid}.log"
            if team.server is not None:
                try:
                    team.procs[vid] = team.server.spawn(
                        cmd[cmd.index("vehicle") :], team.logs.get(vid)
                    )
                except RuntimeError as exc:
                    raise LaunchError(f"vehicle {vid}: {exc}") from None
                continue
            if log_dir is not None:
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
                preexec_fn=arm_death_signal,  # dies with this process, from its first instant
            )
            if out is not subprocess.DEVNULL:
                out.close()
        if opts.external:
            ext = vehicle_command(
                "refswarm", str(mission_path), 0, endpoint, run_id, ov, opts.realtime
            )
            ext = ["refswarm", *ext[ext.index("vehicle") :]]
            print(
                f"refswarm: waiting for vehicles {list(opts.external)}; start each with\n  "
                f"{KEY_ENV}=<team key> "
                + (f"{AUTH_ENV}=1 " if auth else "")
                + " ".join(ext).replace("--id 0", "--id <ID>")
                + f"\n  (from another machine: --connect {endpoint.split('/', 1)[0]}/<this host's "
                f"address>:{endpoint.rsplit(':', 1)[-1]})",
                file=sys.stderr,
            )

        def sender_of(item) -> int | None:
            """The vehicle id the key names (``.../ack/<id>``), None if no team member."""
            tail = item.key.rsplit("/", 1)[-1]
            return int(tail) if tail.isdigit() and int(tail) in records else None

        def take(item) -> tuple[str, int, dict, dict] | None:
            channel = "truth" if "/truth/" in item.key else "ack"
            vid = sender_of(item)
            if vid is None:
                recv.reject(channel, "forged")
                return None
            msg = recv.accept(channel, item.key, item.payload, sender=vid)
            return None if msg is None else (channel, vid, msg[0], msg[1])

        # ---------------------------------------------------------------- join
        rows = {}
        samples = {}
        published = {vid: 0 for vid in ids}
        ready: set[int] = set()
        join_s = start_timeout(len(ids), opts.start_timeout_s)
        deadline = time.monotonic() + join_s
        while len(ready) < len(ids):
            signals.check()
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
                    f"vehicles {missing} did not join within {join_s:.0f} s (router {endpoint})"
                )
            acks.wait(0.1)
            for item in acks.drain():
                got = take(item)
                if got is None:
                    continue
                _, vid, head, arr = got
                try:
                    if head["type"] == "ready":
                        row = np.array(arr["row"][0], dtype=float)
                        sample = np.array(arr["sample"][0], dtype=float)
                        ready.add(vid)
                        rows[vid], samples[vid] = row, sample
                except (KeyError, IndexError, TypeError, ValueError):
                    recv.reject("ack", "malformed")
        figures["join_s"] = round(time.monotonic() - t_spawn, 3)  # spawn to all ready
        observe(scn, mon, 0, tail_from, np.array([rows[v] for v in ids]))
        record(rec, 0, np.array([samples[v] for v in ids]), len(ids), d)
        if log_dir is not None:
            # whole or not at all: tests and tools read it as soon as it exists
            with replacing(log_dir / "team.json") as fh:
                json.dump(
                    {
                        "run_id": run_id,
                        "router": endpoint,
                        "pids": {str(v): p.pid for v, p in team.procs.items()},
                        "fork_server": team.server.proc.pid if team.server else None,
                        "batch_ticks": L,
                        "zenoh_auth": bool(auth),
                    },
                    fh,
                    indent=2,
                )
                fh.write("\n")
        if on_started is not None:
            on_started(team)
        # ---------------------------------------------------------------- clock
        collecting = True
        t_start = time.perf_counter()
        t0_wall = time.monotonic()
        announce: list[list[int]] = []
        left: set[int] = set()
        truth_buf: dict[int, dict[int, tuple]] = {vid: {} for vid in ids}
        spec_len = SPECULATIVE_BATCH if (L < SPECULATIVE_BATCH and not opts.realtime) else 0
        batch = 0
        rollback = False
        rerun_to: int | None = None
        stats = {
            "batches": 0,
            "speculative": 0,
            "rolled_back": 0,
            "deadline_max_s": 0.0,
            "launcher_stalled_s": 0.0,
            "asked_again": 0,
            "answered_when_asked_again": 0,
        }
        recent: list[float] = []
        cpu = _Progress(team.procs)

        stacked: set[int] = set()

        def declare_lost(vid: int, tick: int, why: str) -> None:
            dead.add(vid)
            lost_at[vid] = tick
            lost_why[vid] = why
            if vid not in left:
                announce.append([vid, tick])

        while k < n:
            signals.check()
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
                while (pause := due - time.monotonic()) > 0:
                    signals.check()
                    time.sleep(min(pause, 0.05))
            tick_head = {
                "type": "tick",
                "to": K,
                "counts": {str(v): published[v] for v in ids},
                "lost": announce,
                "batch": batch,
                "spec": spec,
                "rollback": rollback,
            }
            clock_tx.send(tick_head)
            announce = []
            rollback = False
            acked: dict[int, dict] = {}
            t_sent = time.monotonic()
            cpu.start(t_sent, [v for v in ids if v not in dead])
            t_others = 0.0  # when the last vehicle to answer so far answered (since t_sent)
            # time this process itself was not running (a loaded machine): not the vehicles'
            stalled, last_look, confirm_at = 0.0, t_sent, None
            asked_again: set[int] = set()
            next_ask = None  # when the pending vehicles are next asked again
            while True:
                signals.check(INTERRUPT_GRACE_S)  # the batch under way is usually complete
                for vid, proc in team.procs.items():
                    if vid not in dead and proc.poll() is not None:
                        declare_lost(vid, K, f"process exited with code {proc.returncode}")
                for item in acks.drain():
                    got = take(item)
                    if got is None:
                        continue
                    channel, vid, head, arr = got
                    if channel == "truth" and head["type"] == "summary":
                        _load_summary(records[vid], head, arr)  # left on a signal of its own
                        continue
                    if head.get("batch") != batch:
                        continue  # an answer to a batch rolled back or already complete
                    if channel == "truth" and head["type"] == "truth":
                        if "rows" not in arr or arr["rows"].shape[0] != K - k:
                            recv.reject("truth", "malformed")
                            continue
                        truth_buf[vid][K] = (arr, head)
                    elif channel == "ack" and head["type"] == "ack":
                        acked[vid] = head
                    else:
                        continue
                    if vid in acked and K in truth_buf[vid]:
                        t_others = max(t_others, time.monotonic() - t_sent)
                pending = [
                    v for v in ids if v not in dead and not (v in acked and K in truth_buf[v])
                ]
                if not pending:
                    stats["answered_when_asked_again"] += len(asked_again - dead)
                    break
                now = time.monotonic()
                stalled += max(0.0, now - last_look - STALL_S)
                last_look = now
                waited = now - t_sent - stalled
                limit = max(DEADLINE_MIN_S, DEADLINE_FACTOR * max([t_others, *recent]))
                stats["deadline_max_s"] = max(stats["deadline_max_s"], limit)
                stats["launcher_stalled_s"] = max(stats["launcher_stalled_s"], stalled)
                if waited > DEADLINE_MIN_S / 2:
                    cpu.sample(now)
                if waited > limit / 2 and (next_ask is None or now >= next_ask):
                    # a tick or an answer lost in transit: ask again (the same tick, a new
                    # number); a vehicle that answered sends its answer again, one that
                    # never got the tick runs it (docs/control-plane.md)
                    clock_tx.send({**tick_head, "again": pending})
                    asked_again.update(pending)
                    stats["asked_again"] += len(pending)
                    next_ask = now + limit / 2
                if waited > limit and confirm_at is None:
                    confirm_at = now + CONFIRM_S  # answers queued while this process was
                elif waited > limit and now >= confirm_at:  # starved come in meanwhile
                    for vid in pending:
                        cap = max(opts.answer_timeout_s, 3 * limit)
                        if waited < cap and cpu.busy_within(vid, now, limit):
                            continue  # computing: waiting its turn, not dead
                        have = ["ack"] if vid in acked else []
                        have += ["truth"] if K in truth_buf[vid] else []
                        why = (
                            f"no answer within {waited:.1f} s to batch {batch} (to tick {K}; "
                            f"received of it: {have or 'nothing'})"
                        )
                        drops = team.drops_of(vid, t0_wall)
                        if drops:  # a closed link (its or this launcher's) loses messages
                            why += (
                                f" (its liveliness token went away {drops[-1] - t0_wall:.1f} s "
                                "into the run: a Zenoh link closed)"
                            )
                        declare_lost(vid, K, why)
                acks.wait(0.02)
            for vid in dead:
                proc = team.procs.get(vid)
                if proc is not None and proc.poll() is None:
                    if vid not in stacked and lost_why.get(vid, "").startswith("no answer"):
                        stacked.add(vid)
                        with contextlib.suppress(OSError):
                            proc.send_signal(signal.SIGUSR1)  # its stacks, into its log
                            time.sleep(0.2)
                    proc.kill()  # frozen: it was declared lost, it must not come back
            if acked:
                recent.append(t_others)
                del recent[:-RECENT_BATCHES]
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
        # live vehicles whose token went away while the clock ran: a Zenoh link closed (the
        # vehicle's or this launcher's), and what it carried meanwhile was lost; a healthy run
        # has none (docs/performance.md)
        t_end = time.monotonic()
        for v in ids:
            drops = [] if v in dead else team.drops_of(v, t0_wall, t_end)
            if drops:
                relinked[str(v)] = len(drops)
        stats["zenoh_links_closed"] = sorted(int(v) for v in relinked)
        clock_stats.update(stats)
        # ---------------------------------------------------------------- summaries
        sizes: list[int] = []
        ending = True  # every vehicle ran the whole mission

        def canon():
            have = [r for r in records.values() if r.have_summary]
            return canonical_replica(scn.plan, scn.n_ticks, have)[0]

        asked: list[int] = []  # vehicles whose replica history was not the canonical one
        missing = _collect(
            clock_tx, truths, take, records, dead, SUMMARY_TIMEOUT_S, signals, sizes, canon, asked
        )
        clock_stats["histories_asked"] = asked
        if sizes:  # bytes of one summary, smallest and largest (docs/performance.md)
            clock_stats["summary_bytes"] = [min(sizes), max(sizes)]
        if missing:
            missing = sorted(v for v in ids if v not in dead and not records[v].have_summary)
            print(
                f"refswarm: vehicles {missing} sent no summary within {SUMMARY_TIMEOUT_S:.0f} s: "
                "the metrics that need it are null",
                file=sys.stderr,
            )
        for vid in dead:
            records[vid].crashed = True
    except (_Interrupted, KeyboardInterrupt):
        interrupted = True
        wall = time.perf_counter() - t_start
        if collecting and clock_tx is not None:
            # a signal while the summaries of a finished run came in (without their
            # histories): take the rest the same way, briefly; else each with its history
            quick = {"history_s": INTERRUPT_COLLECT_S}
            late = {"canonical": canon, **quick} if ending else quick
            _collect(clock_tx, truths, take, records, dead, INTERRUPT_COLLECT_S, None, **late)
    finally:
        beat_stop.set()
        if beat_thread is not None:
            beat_thread.join(1.0)
        team.stop_all()
        if bus is not None:
            bus.close()
        if router is not None:
            router.close()
        if security is not None:
            security.close()
        if not signals.flag.is_set():
            # After an interrupted run the flag-only handlers stay: a further Ctrl-C must
            # not cut the writing of what was collected short (the caller then exits).
            signals.restore()
        sys.setswitchinterval(switch)
    for vid, K in lost_at.items():
        if vid not in scn.failures.get(K, []):
            scn.failures.setdefault(K, []).append(vid)
    for r in records.values():
        if r.have_summary and not r.replica.has_history:
            r.have_summary = False  # its replica history never came: not collected
    ahead = []
    if interrupted:
        scn.n_ticks = k
        for vid, r in records.items():
            if r.have_summary and r.replica.k != k:
                ahead.append(vid)
                if not _trim_to(r, k):
                    r.have_summary = False
                    r.lost = True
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
    alive_forged = 0
    for name, alive in team.take_alive():
        if alive:
            alive_seen[name] = alive_seen.get(name, 0) + 1
    for name, count in alive_seen.items():
        known = name == "launcher" or (name.isdigit() and int(name) in records)
        # a member's token declared again after its link closed and reopened is not forged
        again = relinked.get(name, 0)
        alive_forged += count if not known else max(0, count - 1 - again)
    figures.update(
        {
            "clock": clock_stats,
            "interrupted": interrupted,
            "uncollected": sorted(v for v in ids if v not in dead and not records[v].have_summary),
            "summaries_ahead": ahead,
            "vehicles_crashed": sorted(lost_at),
            "lost_because": {str(v): why for v, why in sorted(lost_why.items())},
            "control_rejections": _control_figures(recv, records, alive_forged),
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


def _load_summary(record: VehicleRecord, head: dict, arrays: dict) -> bool:
    """Load an authentic summary; an unusable one counts as not received (False)."""
    if record.have_summary:
        return True
    try:
        record.load(head, arrays)
        record.control = dict(head.get("control") or {})
    except (KeyError, TypeError, ValueError, AttributeError):
        record.have_summary = False
        return False
    return True


def _collect(
    clock_tx,
    inbox,
    take,
    records,
    dead,
    timeout_s,
    signals,
    sizes=None,
    canonical=None,
    asked=None,
    history_s: float = 2 * STOP_AGAIN_S,
) -> bool:
    """Ask for the summaries (``stop``) and take them for ``timeout_s`` at most; then ``bye``.
    True if a live vehicle's summary is still missing.

    With ``canonical`` (a callable giving the run's canonical replica) the vehicles send their
    summaries without the replica history, and :func:`_fill_histories` takes it from the
    canonical replica or asks the vehicle for it (for ``history_s`` more at least); without it
    (an interrupted run, cut back to a tick afterwards) every summary carries its history."""
    expect = {v for v in records if v not in dead and not records[v].have_summary}
    end = time.monotonic() + timeout_s

    def summary_in(vid, head, arr, item) -> bool:
        if not _load_summary(records[vid], head, arr):
            return False
        if sizes is not None:
            sizes.append(len(item.payload))
        return True

    stop = {"type": "stop", "history": canonical is None}
    _gather(clock_tx, inbox, take, stop, "summary", expect, end, signals, summary_in)
    if canonical is not None:
        until = max(end, time.monotonic() + history_s)
        got = _fill_histories(clock_tx, inbox, take, records, canonical, until, signals)
        if asked is not None:
            asked.extend(got)
    clock_tx.send({"type": "bye"})
    return any(v not in dead and not r.have_summary for v, r in records.items())


def _gather(clock_tx, inbox, take, msg, kind, want, end, signals, took) -> None:
    """Send ``msg`` (a header, or a callable making it from what is still wanted; again every
    :data:`STOP_AGAIN_S`: it may be lost in transit) and take
    the vehicles' ``kind`` messages on ``truth/<id>`` until ``end``, while ``want`` (vehicle
    ids) is not empty; ``took(vid, head, arrays, item)`` says whether a message settles its
    vehicle (which then leaves ``want``)."""
    clock_tx.send(msg() if callable(msg) else msg)
    again = time.monotonic() + STOP_AGAIN_S
    while want and time.monotonic() < end:
        if signals is not None:
            signals.check()
        if time.monotonic() > again:
            clock_tx.send(msg() if callable(msg) else msg)
            again = time.monotonic() + STOP_AGAIN_S
        inbox.wait(0.05)
        for item in inbox.drain():
            got = take(item)
            if got is None:
                continue
            channel, vid, head, arr = got
            if channel == "truth" and head["type"] == kind and vid in want:
                if took(vid, head, arr, item):
                    want.discard(vid)


def _fill_histories(clock_tx, inbox, take, records, canonical, end: float, signals) -> list[int]:
    """Give every summary sent without its replica history that history: the canonical
    replica's where the digests agree (the same bytes), the vehicle's own, asked for with
    ``history``, where they do not.  A vehicle whose history does not come by ``end`` counts
    as not collected.  Returns the vehicles asked."""
    need = [v for v, r in records.items() if r.have_summary and not r.replica.has_history]
    if not need:
        return []
    canon = canonical()
    views: dict[tuple[int, int], np.ndarray] = {}
    want = set()
    for vid in need:
        rep = records[vid].replica
        span = (rep.k0, rep.k)
        if span not in views and 0 <= rep.k0 <= rep.k <= canon.k:
            views[span] = canon.history(*span)  # one array for every vehicle of that span
        if span not in views or not records[vid].take_history(views[span]):
            want.add(vid)
    asked = sorted(want)
    if want:

        def history_in(vid, head, arr, item) -> bool:
            hist = arr.get("history")
            return isinstance(hist, np.ndarray) and records[vid].take_history(np.array(hist))

        def msg() -> dict:
            return {"type": "history", "ids": sorted(want)}

        _gather(clock_tx, inbox, take, msg, "history", want, end, signals, history_in)
    for vid in want:
        records[vid].have_summary = False  # its history never came: not collected
    return asked


__all__ = [
    "LaunchError",
    "LaunchOptions",
    "batch_ticks",
    "mark_uncollected",
    "prepare_designs",
    "prepare_kernels",
    "run_processes",
    "start_timeout",
    "vehicle_command",
]
