"""Helpers of the multi-process Zenoh tests: runs, process checks, a CPU hog."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

from refswarm.missions.build import Overrides
from refswarm.missions.launcher import LaunchOptions, run_processes
from refswarm.missions.rundir import LIBRARY
from refswarm.missions.scoring import WALL_CLOCK_KEYS, score

ROOT = Path(__file__).resolve().parents[2]
REJECTED = ("rejected_replayed", "rejected_forged", "rejected_malformed")


def vehicle_processes(run_id: str) -> list[int]:
    """Pids of live ``refswarm vehicle`` processes of this run (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().split(b"\0")
            state = Path(f"/proc/{d}/stat").read_text().split()[2]
        except OSError:
            continue
        if is_vehicle_cmd(cmd) and run_id.encode() in cmd and state != "Z":
            out.append(int(d))
    return out


SERVER_MODULE = b"refswarm.missions.vehicle_server"


def is_vehicle_cmd(cmd: list[bytes]) -> bool:
    """A ``refswarm vehicle`` command line, or the vehicle fork server's (which its forked
    vehicles share)."""
    return b"vehicle" in cmd or SERVER_MODULE in cmd


def _kids(pid: int) -> list[int]:
    try:
        return [int(k) for k in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _cmd(pid: int) -> list[bytes]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return []


def launched_vehicles(launcher: int) -> list[int]:
    """Pids of the vehicle processes a launcher started, as executed (its children running
    ``refswarm vehicle``) or forked (the children of its fork server), zombies left out."""
    out = []
    for kid in _kids(launcher):
        cmd = _cmd(kid)
        if SERVER_MODULE in cmd:
            out += [v for v in _kids(kid) if alive(v)]
        elif b"vehicle" in cmd and alive(kid):
            out.append(kid)
    return out


def unique_run_id(name: str) -> str:
    """A run id no other test session on this machine uses (tests find and kill vehicle
    processes by their run id: two suites side by side must not touch each other's)."""
    return f"{name}-{os.getpid()}-{uuid.uuid4().hex[:6]}"


def alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def run_zenoh(name, ov=None, progress=None, on_started=None, tmp=None, check=True, **opts):
    res, fig = run_processes(
        LIBRARY / f"{name}.yaml",
        ov,
        LaunchOptions(log_dir=tmp, **opts),
        progress=progress,
        on_started=on_started,
    )
    if check:  # processes the launcher started are gone when it returns
        assert vehicle_processes(fig["run_id"]) == []
    sc, log = score(res)
    return sc, log, res, fig


def strip(sc, *drop):
    """Metrics without the wall-clock ones (and ``drop``)."""
    m = dict(sc["metrics"])
    for k in (*WALL_CLOCK_KEYS, *drop):
        m.pop(k)
    return m


def inproc(name, ov):
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.runner import run

    path = LIBRARY / f"{name}.yaml"
    mission, lines, _ = load(path)
    res = run(build(mission, lines, str(path), ov or Overrides()))
    sc, log = score(res)
    return sc, log, res


@contextlib.contextmanager
def cpu_hog(n: int = 2):
    """``n`` busy processes (one per core) for the duration of the block."""
    procs = [
        subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
        for _ in range(n)
    ]
    try:
        yield procs
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGKILL)
            p.wait(5)


def wait_until(predicate, timeout: float, step: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return predicate()
