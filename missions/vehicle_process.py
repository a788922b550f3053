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

It exits (closing its Zenoh session, which a process must do to exit at all) on SIGTERM /
SIGINT, and when the launcher's liveliness token disappears.  Started by hand on another
machine it needs the mission file, ``--id``, ``--connect`` (the router), ``--run-id`` and the
team key in ``REFSWARM_KEY`` (64 hex digits), the same overrides as the launcher.

This entry point lives in ``missions/`` (not ``agents/`` as DESIGN.md's layout suggests)
because it builds the vehicle from a mission file, and ``agents`` may not import ``missions``.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

KEY_ENV = "REFSWARM_KEY"


class _Stop(Exception):
    pass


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


#: What a vehicle process must not import (plotting, design, scoring, the JIT compiler).
HEAVY_MODULES = (
    "matplotlib",
    "control",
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
    """A copy of the vehicle (not of its link, plan or targets) to roll a speculative batch
    back to; the copy is exact (same bits), so a re-run is the run that would have been."""
    import copy

    memo = {id(ep): ep, id(v.replica.plan): v.replica.plan, id(v.targets): v.targets}
    return copy.deepcopy(v, memo), ep.snapshot(), k


def _restore(checkpoint: tuple):
    v, snap, k = checkpoint
    return v, snap, k


def _await_bye(clock, wkey, stop, resend, timeout_s: float = 20.0) -> None:
    """Keep the session open until the launcher confirms the summary (closing a session
    at once can drop a large message still in flight); re-send it every 2 s."""
    from refswarm.missions.wire import WireError, unpack

    end = time.monotonic() + timeout_s
    next_resend = time.monotonic() + 2.0
    while time.monotonic() < end and not stop.is_set():
        clock.wait(0.1)
        for item in clock.drain():
            try:
                head, _ = unpack(wkey, item.payload)
            except WireError:
                continue
            if head.get("type") == "bye":
                return
        if time.monotonic() > next_resend:
            resend()
            next_resend += 2.0


def _close_bridge(bridge, vid: int) -> None:
    """Stop the MAVLink bridge (if any, once) and log its summary line."""
    if bridge is not None and not bridge.closed:
        bridge.close()
        print(f"refswarm vehicle {vid}: MAVLink {bridge.summary_json()}", flush=True)


def run_vehicle(args) -> int:
    """Body of ``refswarm vehicle`` (exit codes as the CLI: 0 ok, 2 bad input, 3 internal)."""
    from refswarm.comms.zenoh_session import ZenohBus
    from refswarm.comms.zenoh_transport import ZenohTransport
    from refswarm.missions.build import Overrides, build
    from refswarm.missions.loader import MissionError, load
    from refswarm.missions.mavlink_run import attach as attach_mavlink
    from refswarm.missions.records import summary
    from refswarm.missions.runner import sample_truth, tick_truth
    from refswarm.missions.wire import WireError, pack, unpack, wire_key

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
    stop = threading.Event()
    # Zenoh callbacks run on Zenoh's threads and need the GIL: with the default 5 ms switch
    # interval a busy main thread delays every delivery by up to 5 ms.
    sys.setswitchinterval(0.0005)

    def on_signal(signum, frame):
        stop.set()
        raise _Stop()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    wkey = wire_key(key)
    bridge = None
    try:
        bus = ZenohBus(args.run_id, connect=[args.connect])
    except Exception as exc:  # noqa: BLE001 - zenoh reports bad endpoints as ZError
        print(
            f"refswarm vehicle: cannot open a Zenoh session to {args.connect}: {exc}",
            file=sys.stderr,
        )
        return 2
    compute_below_link()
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
        clock = bus.subscribe("clock")

        def on_alive(name: str, alive: bool) -> None:
            if name == "launcher" and not alive:
                stop.set()

        bus.watch_alive(on_alive)
        bus.declare_alive(str(args.id))
        me = f"{args.id}"
        every = scn.mission.record_every
        n_ticks = scn.n_ticks
        ready = pack(
            wkey,
            {"type": "ready", "id": args.id, "tick": 0, "published": 0},
            {"row": tick_truth(v)[None], "sample": sample_truth(v, 0)[None]},
        )
        bus.put(f"ack/{me}", ready)
        ready_s, ready_rss = _seconds_since_process_start(), resident_mb()
        ready_cpu = time.process_time()
        started = False
        next_ready = time.monotonic() + 1.0
        k = 0
        checkpoint = None
        while not stop.is_set():
            if not clock.wait(0.2):
                if not started and time.monotonic() > next_ready:
                    bus.put(f"ack/{me}", ready)  # started before the launcher listened
                    next_ready += 1.0
                continue
            started = True
            for item in clock.drain():
                try:
                    head, _ = unpack(wkey, item.payload)
                except WireError:
                    continue  # not from our launcher
                if head["type"] == "stop":
                    _close_bridge(bridge, args.id)  # before the launcher may end us
                    print(
                        f"refswarm vehicle {args.id}: footprint {footprint(ready_s, ready_cpu, ready_rss)}",
                        flush=True,
                    )
                    ep.flush()
                    h, arrays = summary(v, ep)
                    final = pack(wkey, h, arrays)
                    bus.put(f"truth/{me}", final)
                    _await_bye(clock, wkey, stop, lambda f=final: bus.put(f"truth/{me}", f))
                    return 0
                if head["type"] != "tick":
                    continue
                K = min(int(head["to"]), n_ticks)
                if head.get("rollback") and checkpoint is not None:
                    v, snap, k = _restore(checkpoint)
                    ep.restore(snap)
                    transport.stats = ep.stats
                else:
                    ep.flush()
                ep.speculative = False
                checkpoint = None
                for vid, tick in head["lost"]:
                    ep.announce_lost(int(vid), int(tick))
                if not args.realtime:
                    counts = {int(s): int(n) for s, n in head["counts"].items()}
                    ep.wait_for(counts)
                if head.get("spec"):
                    checkpoint = _checkpoint(v, ep, k)
                    ep.speculative = True
                left_before = ep.left_at
                rows, sticks, samples = [], [], []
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
                batch = head.get("batch", 0)
                arrays = {"rows": np.array(rows).reshape(len(rows), -1)}
                if samples:
                    arrays["samples"] = np.array(samples)
                    arrays["sample_ticks"] = np.array(sticks, dtype=np.int64)
                bus.put(
                    f"truth/{me}",
                    pack(wkey, {"type": "truth", "id": args.id, "to": K, "batch": batch}, arrays),
                )
                bus.put(
                    f"ack/{me}",
                    pack(
                        wkey,
                        {
                            "type": "ack",
                            "id": args.id,
                            "tick": K,
                            "batch": batch,
                            "published": ep.counter,
                            "left": ep.left_at,
                            "first_send": first,
                        },
                    ),
                )
        return 0
    except _Stop:
        return 0
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        _close_bridge(bridge, args.id)
        bus.close()


__all__ = ["KEY_ENV", "run_vehicle", "team_key"]
