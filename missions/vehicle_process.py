"""``refswarm vehicle``: one vehicle of a mission as its own operating-system process.

The process builds *only its own* vehicle from the mission file (plant, adaptive controller,
replica of every teammate's reference system, decision maker), joins the team over Zenoh
(:class:`refswarm.comms.zenoh_transport.ZenohEndpoint` on ``team/**``), holds the liveliness token
``alive/<id>`` and follows the launcher's clock:

1. on start it sends ``ready`` (its tick-0 ground truth) on ``ack/<id>``;
2. on each ``clock`` message ``{to: K, counts, lost}`` it waits until it holds every team
   message its teammates published before the batch (``counts``; lockstep only), takes the
   presence changes ``lost``, runs ticks ``k .. K-1`` (scheduled failures included), sends the
   batch's ground truth on ``truth/<id>`` and then ``ack/<id>`` (its publication count, and
   the tick it left the team if it did);
3. on ``stop`` it sends its summary (decision log, apply records, replica history, counters)
   on ``truth/<id>`` and exits.

Every control message it takes is authenticated, bound to the run and strictly newer than the
last one (:class:`refswarm.missions.wire.ControlReceiver`); anything else, and any authentic
message whose content does not fit (a batch not ahead of the vehicle), is dropped and counted,
never raised.  It leaves, closing its Zenoh session (which a process must do to exit at all):

* on SIGTERM / SIGINT: the handler only sets a flag; the loop then sends the summary it has
  (an interrupted run is scored from it) and exits within about a second;
* when its launcher dies: a locally started vehicle asks the kernel for SIGTERM at its parent's
  death (``PR_SET_PDEATHSIG``, armed before exec); a vehicle started by hand or elsewhere
  leaves when it has heard no authenticated launcher message (``beat`` every 0.25 s, or
  ``clock``) for :data:`WATCHDOG_S` seconds.
  Liveliness tokens decide nothing: a foreign session can declare them.

Started by hand on another machine it needs the mission file, ``--id``, ``--connect`` (the
router), ``--run-id`` and the team key in ``REFSWARM_KEY`` (64 hex digits), the same overrides
as the launcher, and ``REFSWARM_ZENOH_AUTH=1`` when the router requires the run's credentials
(docs/multi-machine.md).

This entry point lives in ``missions/`` (not ``agents/`` as DESIGN.md's layout suggests)
because it builds the vehicle from a mission file, and ``agents`` may not import ``missions``.
"""

from __future__ import annotations

import faulthandler
import functools
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from refswarm.missions.lifetime import (
    BEAT_S,
    PARENT_ENV,
    WATCHDOG_CONFIRM_S,
    WATCHDOG_S,
    die_with_parent,
    parent_gone,
    start_timeout,
    watches_its_launcher,
)

KEY_ENV = "REFSWARM_KEY"
#: A directory: every vehicle process runs under ``cProfile`` and leaves its statistics there
#: (``vehicle-<id>.prof``, for ``python -m pstats``): where a vehicle's CPU goes in a real run.
PROFILE_ENV = "REFSWARM_PROFILE"
#: After a signal, how long the summary may take to be confirmed (``bye``).
SIGNAL_BYE_S = 1.0


def team_key(text: str | None) -> bytes:
    """The 32-byte team key from its hex form (``REFSWARM_KEY``); ValueError if unusable."""
    if not text:
        raise ValueError(f"no team key: set {KEY_ENV} to 64 hex digits (the launcher's key)")
    try:
        key = bytes.fromhex(text.strip())
    except ValueError:
        raise ValueError(f"{KEY_ENV} is not hexadecimal") from None
    if len(key) < 16:
        raise ValueError(f"{KEY_ENV} must hold at least 16 bytes (32 hex digits)")
    return key


#: What a vehicle process must not import (plotting, design, scoring, the JIT compiler,
#: SciPy: 17 MB and 0.25 s for one matrix exponential).
HEAVY_MODULES = (
    "matplotlib",
    "control",
    "scipy",
    "numba",
    "llvmlite",
    "refswarm.missions.scoring",
    "refswarm.missions.plots",
)


def _seconds_since_process_start() -> float:
    """Wall seconds since this process was created (Linux ``/proc``; 0.0 elsewhere)."""
    try:
        start_ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return 0.0


def resident_mb() -> float:
    """Current resident memory of this process (``/proc/self/statm``; 0.0 elsewhere)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def footprint(ready_s: float, ready_cpu_s: float, ready_rss_mb: float) -> dict:
    """Start-up time (process creation to ``ready``: wall and CPU seconds), resident memory
    (at ``ready``, now and peak) and any heavy
    module imported: the lean-vehicle figures (``docs/performance.md``)."""
    peak_kb = 0  # VmHWM: this image's peak (ru_maxrss would count the launcher's pre-exec fork)
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                peak_kb = int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return {
        "ready_s": round(ready_s, 3),
        "ready_cpu_s": round(ready_cpu_s, 3),
        "ready_rss_mb": round(ready_rss_mb, 1),
        "rss_mb": round(resident_mb(), 1),
        "peak_rss_mb": round(peak_kb / 1024.0, 1),
        "heavy_modules": [m for m in HEAVY_MODULES if m in sys.modules],
    }


#: How much lower than its Zenoh threads a vehicle's computing thread runs (``nice`` steps).
COMPUTE_NICE = 5


def compute_below_link(step: int = COMPUTE_NICE) -> bool:
    """Lower the priority of the calling (computing) thread only, once the Zenoh session's
    threads exist: on a loaded machine the session's keep-alives then still go out within
    the lease, so a vehicle that is merely slow is not taken for lost (Linux: ``nice``
    is per thread; elsewhere nothing is changed).  True if the priority was lowered."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        tid = threading.get_native_id()
        now = os.getpriority(os.PRIO_PROCESS, tid)
        os.setpriority(os.PRIO_PROCESS, tid, min(19, now + step))
        return True
    except OSError:
        return False


def _checkpoint(v, ep, k: int) -> tuple:
    """What a speculative batch rolls back to: the vehicle (:func:`_vehicle_copy`), its
    endpoint's receiving and sending state, the tick, and the live replica (its journal)."""
    return _vehicle_copy(v, ep), ep.snapshot(), k, v.replica


def _vehicle_copy(v, ep):
    """A copy of the vehicle (not of its link, plan or targets); exact (same bits), so a
    re-run is the run that would have been.  The replica's history ring is shared with the
    copy: the live replica journals the slots it overwrites from now on, and a rollback
    (:func:`_restore`) writes them back."""
    import copy

    rep = v.replica
    memo = {id(ep): ep, id(rep.plan): rep.plan, id(v.targets): v.targets, id(rep._hist): rep._hist}
    saved = copy.deepcopy(v, memo)
    rep.journal()
    return saved


def _commit(checkpoint: tuple | None) -> None:
    """The speculative batch stands: stop journalling its replica's overwrites."""
    if checkpoint is not None:
        checkpoint[3].end_journal()


def _restore(checkpoint: tuple):
    v, snap, k, live = checkpoint
    live.undo_journal()  # the ring the copy shares, back as it was at the checkpoint
    return v, snap, k


def _await_bye(
    clock, recv, resend, timeout_s: float = 20.0, stop=None, on_history=None, me=None
) -> None:
    """Keep the session open until the launcher confirms the summary (closing a session
    at once can drop a large message still in flight); re-send it every 2 s; send the
    replica history (``on_history``) when a ``history`` request names ``me``.  Each
    authentic launcher message gives ``timeout_s`` again.  Returns early when ``stop`` is
    set or the launcher died."""
    end = time.monotonic() + timeout_s
    next_resend = time.monotonic() + 2.0
    while time.monotonic() < end and not (stop is not None and stop.is_set()):
        if parent_gone():
            return
        clock.wait(0.05)
        for item in clock.drain():
            if item.key.endswith("/beat"):
                recv.accept("beat", item.key, item.payload)
                continue
            msg = recv.accept("clock", item.key, item.payload)
            if msg is None:
                continue
            end = time.monotonic() + timeout_s
            kind = msg[0].get("type")
            if kind == "bye":
                return
            ids = msg[0].get("ids")
            if kind == "history" and on_history is not None and isinstance(ids, list) and me in ids:
                on_history()
        if time.monotonic() > next_resend:
            resend()
            next_resend += 2.0


def _close_bridge(bridge, vid: int) -> None:
    """Stop the MAVLink bridge (if any, once) and log its summary line."""
    if bridge is not None and not bridge.closed:
        bridge.close()
        print(f"refswarm vehicle {vid}: MAVLink {bridge.summary_json()}", flush=True)


class _StopOrSilent:
    """Ends a wait for teammates' frames on a signal, or when the launcher has fallen silent
    (its beat comes every 0.25 s): teammates killed with their launcher never send theirs, and
    the watchdog is only checked between batches."""

    def __init__(self, stop: threading.Event, clock, heard: float | None) -> None:
        self.stop, self.clock, self.heard = stop, clock, heard

    def is_set(self) -> bool:
        if self.stop.is_set():
            return True
        last = self.clock.newest()
        t = last.t if last is not None else self.heard
        return t is not None and time.monotonic() - t > WATCHDOG_S and watches_its_launcher()


def _wait_frames(ep, counts, stop, clock, heard) -> bool:
    """Wait for the teammates' frames of a batch (as :meth:`ZenohEndpoint.wait_for`); False
    when the launcher has fallen silent meanwhile (teammates killed with it never send
    theirs), confirmed by one more :data:`WATCHDOG_CONFIRM_S` of silence."""
    silent = _StopOrSilent(stop, clock, heard)
    while not ep.wait_for(counts, stop=silent):
        if stop.is_set() or not silent.is_set():
            return True  # a signal (handled by the caller), or the usual wait timeout
        clock.wait(WATCHDOG_CONFIRM_S)
        last = clock.newest()
        if last is None or time.monotonic() - last.t > WATCHDOG_S:
            return False
        silent.heard = last.t  # the launcher was only slow: wait on
    return True


class _Batch:
    """A validated ``tick`` message (nothing of the vehicle changes until it validates)."""

    def __init__(self, head: dict, k: int, n_ticks: int, can_roll_back: bool) -> None:
        self.to = min(int(head["to"]), n_ticks)
        self.batch = int(head.get("batch", 0))
        self.counts = {int(s): int(n) for s, n in dict(head["counts"]).items()}
        self.lost = [(int(vid), int(tick)) for vid, tick in head["lost"]]
        self.spec = bool(head.get("spec"))
        self.rollback = bool(head.get("rollback")) and can_roll_back
        if not self.rollback and self.to <= k:
            raise ValueError(f"batch to tick {self.to} is not ahead of tick {k}")


def run_vehicle(args) -> int:
    """``refswarm vehicle`` (exit codes as the CLI: 0 ok, 1 launcher lost, 2 bad input).

    The process ends here (``os._exit`` once its output is flushed and its Zenoh session
    closed): the interpreter's own shutdown with Zenoh's runtime loaded takes about a second,
    too long for a prompt stop."""
    prof_dir = os.environ.get(PROFILE_ENV)
    if prof_dir:
        import cProfile

        prof = cProfile.Profile(time.thread_time)  # this thread's CPU, not the wall
        prof.enable()
    rc = _run_vehicle(args)
    if prof_dir:
        prof.disable()
        prof.dump_stats(str(Path(prof_dir) / f"vehicle-{args.id}.prof"))
        cpu = time.process_time()
        main = time.thread_time()
        Path(prof_dir, f"vehicle-{args.id}.cpu").write_text(f"{cpu} {main}\n")
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


def _run_vehicle(args) -> int:
    from refswarm.comms.zenoh_security import AUTH_ENV, credentials, tls_from_env
    from refswarm.comms.zenoh_session import ZenohBus
    from refswarm.comms.zenoh_transport import ZenohTransport
    from refswarm.missions.build import Overrides, build
    from refswarm.missions.loader import MissionError, load
    from refswarm.missions.mavlink_run import attach as attach_mavlink
    from refswarm.missions.records import replica_history, summary
    from refswarm.missions.runner import sample_truth, tick_truth
    from refswarm.missions.wire import ControlReceiver, ControlSender, wire_key

    stop = threading.Event()

    def on_signal(signum, frame):  # only a flag: a handler that raises can escape a finally
        stop.set()

    # SIGTERM keeps its default action until the loop starts: a launcher that dies (the
    # parent-death signal, armed by the CLI before any heavy import) or stops the team while
    # this vehicle is still starting ends it at once; there is nothing to hand over yet.
    signal.signal(signal.SIGINT, on_signal)
    # the launcher sends SIGUSR1 before it kills a vehicle that stopped answering: every
    # thread's stack goes to this vehicle's log (where it was stuck), then the clock loop's
    # state (``where``: the tick, the last batch accepted and answered, the control counters)
    where: dict = {}

    def on_usr1(signum, frame):
        state = {x: v for x, v in where.items() if x not in ("heard", "recv")}
        if where.get("heard") is not None:
            state["heard_ago"] = time.monotonic() - where["heard"]
        if "recv" in where:
            state["control"] = where["recv"].report()
        print(f"refswarm vehicle: clock state {state}", file=sys.stderr, flush=True)

    signal.signal(signal.SIGUSR1, on_usr1)
    faulthandler.register(signal.SIGUSR1, file=sys.stderr, all_threads=True, chain=True)
    die_with_parent()
    try:
        key = team_key(os.environ.get(KEY_ENV))
    except ValueError as exc:
        print(f"refswarm vehicle: {exc}", file=sys.stderr)
        return 2
    ov = Overrides.from_args(args)
    try:
        mission, lines, _ = load(Path(args.mission))
    except MissionError as exc:
        print(f"refswarm vehicle: {exc}", file=sys.stderr)
        return 2
    if args.id not in [v.id for v in mission.team.vehicles]:
        print(f"refswarm vehicle: mission has no vehicle with id {args.id}", file=sys.stderr)
        return 2
    # Zenoh callbacks run on Zenoh's threads and need the GIL: with the default 5 ms switch
    # interval a busy main thread delays every delivery by up to 5 ms.
    sys.setswitchinterval(0.0005)
    wkey = wire_key(key)
    bridge = None
    cred = credentials(key, args.run_id, args.id) if os.environ.get(AUTH_ENV) == "1" else None
    tls = tls_from_env(listening=False) if args.connect.startswith("tls/") else None
    try:
        bus = ZenohBus(
            args.run_id,
            connect=[args.connect],
            credentials=cred,
            tls=tls,
            short_slices=args.realtime,  # latency matters in real time only
        )
    except Exception as exc:  # noqa: BLE001 - zenoh reports bad endpoints as ZError
        print(
            f"refswarm vehicle: cannot open a Zenoh session to {args.connect}: "
            f"{str(exc).split('!')[0]}",
            file=sys.stderr,
        )
        return 2
    compute_below_link()
    if stop.is_set():  # Ctrl-C while starting
        bus.close()
        return 0
    try:
        transport = ZenohTransport(bus, key, realtime=args.realtime)
        try:
            scn = build(
                mission, lines, args.mission, ov, only={args.id}, transport=transport, key=key
            )
        except MissionError as exc:
            print(f"refswarm vehicle: {exc}", file=sys.stderr)
            return 2
        v = scn.vehicles[0]
        try:  # issue 6: --mavlink / --stream-setpoints (missions/mavlink_run.py)
            bridge = attach_mavlink(v, args)
        except (ValueError, OSError) as exc:
            print(f"refswarm vehicle: MAVLink: {exc}", file=sys.stderr)
            return 2
        ep = transport.endpoints[args.id]
        me = f"{args.id}"
        recv = ControlReceiver(wkey, args.run_id)
        ack_tx = ControlSender(wkey, args.run_id, lambda d: bus.put(f"ack/{me}", d))
        truth_tx = ControlSender(wkey, args.run_id, lambda d: bus.put(f"truth/{me}", d))
        clock = bus.subscribe("clock")
        bus.subscribe("beat", clock)
        bus.declare_alive(me)
        every = scn.mission.record_every
        n_ticks = scn.n_ticks
        ready_head = {"type": "ready", "id": args.id, "tick": 0, "published": 0}
        ready_arr = {"row": tick_truth(v)[None], "sample": sample_truth(v, 0)[None]}
        ack_tx.send(ready_head, ready_arr)
        ready_s, ready_rss = _seconds_since_process_start(), resident_mb()
        ready_cpu = time.process_time()
        next_ready = time.monotonic() + 1.0
        heard: float | None = None  # arrival time of the last authentic launcher message
        patience = start_timeout(len(mission.team.vehicles))
        give_up = time.monotonic() + patience  # a launcher never heard: it is not coming
        confirmed: float | None = None
        k = 0
        checkpoint = None
        answered: tuple | None = None  # (batch, truth header, truth arrays, ack header)
        drop_truth = getattr(args, "drop_truth_of_batch", None)  # fault injection (tests)

        signal.signal(signal.SIGTERM, on_signal)
        if parent_gone():  # it died while this vehicle was starting
            stop.set()

        ended: dict = {}  # the replica history once the vehicle stopped ticking

        def final_history() -> np.ndarray:
            # built once, not at every re-sent summary (up to 6 MB and its digest)
            key = (id(v), v.replica.k)
            if ended.get("key") != key:
                ended.update(key=key, hist=replica_history(v))
            return ended["hist"]

        def send_summary(interrupted: bool = False, history: bool = True) -> None:
            _close_bridge(bridge, args.id)  # before the launcher may end us
            h, arrays = summary(v, ep, history=history, hist=final_history())
            h["control"] = recv.report()
            h["interrupted"] = interrupted
            truth_tx.send(h, arrays)

        drop_history = [bool(getattr(args, "drop_history_once", False))]  # fault injection

        def send_history() -> None:  # asked for: not the canonical one (records.py)
            if drop_history[0]:
                drop_history[0] = False  # lost once, as a message in transit would be
                return
            head = {"type": "history", "id": args.id, "k": v.replica.k}
            truth_tx.send(head, {"history": final_history()})

        while not stop.is_set():
            where.update(k=k, heard=heard, recv=recv)
            got = clock.wait(0.2)
            accepted = []
            for item in clock.drain() if got else ():
                channel = "beat" if item.key.endswith("/beat") else "clock"
                where[f"{channel}_items"] = where.get(f"{channel}_items", 0) + 1
                msg = recv.accept(channel, item.key, item.payload)
                if msg is not None:
                    heard = item.t if heard is None else max(heard, item.t)
                    if channel == "clock":
                        accepted.append(msg[0])
            if heard is None and time.monotonic() > give_up and watches_its_launcher():
                print(
                    f"refswarm vehicle {args.id}: no launcher heard in {patience:.0f} s: leaving",
                    flush=True,
                )
                return 1
            if not accepted and k == 0 and time.monotonic() > next_ready:
                ack_tx.send(ready_head, ready_arr)  # started before the launcher listened
                next_ready = time.monotonic() + 1.0
            silence = time.monotonic() - heard if heard is not None else 0.0
            if silence > WATCHDOG_S - WATCHDOG_CONFIRM_S and watches_its_launcher():
                if confirmed != heard:  # once per silence: if this process itself was
                    confirmed = heard  # starved, the beats queued in its socket come now
                    clock.wait(WATCHDOG_CONFIRM_S)
                    continue
                print(
                    f"refswarm vehicle {args.id}: no authenticated message from the launcher "
                    f"for {WATCHDOG_S:.0f} s: leaving",
                    flush=True,
                )
                return 1
            for head in accepted:
                kind = head["type"]
                if kind == "stop":
                    print(
                        f"refswarm vehicle {args.id}: footprint "
                        f"{footprint(ready_s, ready_cpu, ready_rss)}",
                        flush=True,
                    )
                    ep.flush()
                    full = head.get("history", True) is not False  # False: its digest only
                    send_summary(history=full)
                    _await_bye(
                        clock,
                        recv,
                        functools.partial(send_summary, history=full),
                        stop=stop,
                        on_history=send_history,
                        me=args.id,
                    )
                    return 0
                if kind != "tick":
                    continue
                again = head.get("again")  # the launcher asks again: an answer went missing
                if again is not None and answered is not None:
                    try:
                        asked = int(head["batch"])
                    except (KeyError, TypeError, ValueError):
                        asked = None
                    if asked is not None and asked <= answered[0]:
                        if asked == answered[0] and isinstance(again, list) and args.id in again:
                            truth_tx.send(answered[1], answered[2])
                            ack_tx.send(answered[3])
                            where["answers_resent"] = where.get("answers_resent", 0) + 1
                        continue  # answered already (a tick lost in transit is taken below)
                where["last_tick"] = {
                    x: head.get(x) for x in ("batch", "to", "spec", "rollback", "n")
                }
                try:
                    job = _Batch(head, k, n_ticks, checkpoint is not None)
                except (KeyError, TypeError, ValueError, AttributeError):
                    recv.reject("clock", "malformed")  # authentic, new, but unusable
                    continue
                if job.rollback:
                    v, snap, k = _restore(checkpoint)
                    ep.restore(snap)
                    transport.stats = ep.stats
                    if job.to <= k:
                        recv.reject("clock", "malformed")
                        continue
                else:
                    _commit(checkpoint)
                    ep.flush()
                ep.speculative = False
                checkpoint = None
                for vid, tick in job.lost:
                    if vid in scn.plan.ids:
                        ep.announce_lost(vid, tick)
                if not args.realtime and not _wait_frames(ep, job.counts, stop, clock, heard):
                    print(
                        f"refswarm vehicle {args.id}: no authenticated message from the launcher "
                        f"for {WATCHDOG_S:.0f} s: leaving",
                        flush=True,
                    )
                    return 1
                if job.spec:
                    checkpoint = _checkpoint(v, ep, k)
                    ep.speculative = True
                left_before = ep.left_at
                rows, sticks, samples = [], [], []
                K = job.to
                while k < K:
                    if args.id in scn.failures.get(k, ()):
                        v.fail(k)
                    v.tick(k)
                    k += 1
                    rows.append(tick_truth(v))
                    if k % every == 0 or k == n_ticks:
                        sticks.append(k)
                        samples.append(sample_truth(v, k))
                first = ep.first_held()
                if ep.left_at is not None and left_before is None:
                    first = ep.left_at if first is None else min(first, ep.left_at)
                arrays = {"rows": np.array(rows).reshape(len(rows), -1)}
                if samples:
                    arrays["samples"] = np.array(samples)
                    arrays["sample_ticks"] = np.array(sticks, dtype=np.int64)
                truth_head = {"type": "truth", "id": args.id, "to": K, "batch": job.batch}
                ack_head = {
                    "type": "ack",
                    "id": args.id,
                    "tick": K,
                    "batch": job.batch,
                    "published": ep.counter,
                    "left": ep.left_at,
                    "first_send": first,
                }
                answered = (job.batch, truth_head, arrays, ack_head)
                where["answered"] = (job.batch, K)
                if drop_truth == job.batch:
                    drop_truth = None  # lost once, as a message in transit would be
                else:
                    truth_tx.send(truth_head, arrays)
                ack_tx.send(ack_head)
        # A signal: leave the summary we have for the launcher (an interrupted run is
        # scored from it) unless the launcher is gone.
        if heard is not None and not parent_gone():
            send_summary(interrupted=True)
            _await_bye(clock, recv, lambda: None, timeout_s=SIGNAL_BYE_S)
        return 0
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        _close_bridge(bridge, args.id)
        bus.close()


__all__ = [
    "BEAT_S",
    "KEY_ENV",
    "PARENT_ENV",
    "WATCHDOG_S",
    "die_with_parent",
    "run_vehicle",
    "team_key",
]
