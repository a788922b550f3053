"""The vehicle fork server: one process that imports a vehicle's modules once and forks every
vehicle process of a run from itself (``REFSWARM_SPAWN=fork``, the default on Linux).

An interpreter that starts and imports numpy, the mission schema, the kernels and the
Zenoh bindings costs each ``refswarm vehicle`` about 0.4 CPU seconds; 64 of them starting
together on 2 cores took 35 s.  Forked from a server that has done it once, a vehicle starts
in milliseconds and shares the server's pages copy-on-write (its proportional set size,
PSS, is what it costs the machine: docs/performance.md).  Each forked vehicle runs the very
code of ``refswarm vehicle`` (:func:`refswarm.missions.cli.main` with the same arguments).

Nothing that cannot be forked exists in the server: no thread, no Zenoh session (the bindings
start their runtime at the first session, which each vehicle opens after the fork); the
server checks that it is single-threaded before each fork and refuses otherwise.

Lifetime (docs/control-plane.md), the same properties as vehicles the launcher executes:

* the server dies with its launcher (``PR_SET_PDEATHSIG`` = SIGKILL, armed before exec) and
  leaves when its command pipe closes; each vehicle dies with the server (SIGTERM, armed
  first thing in the child as in ``refswarm vehicle``), so a vehicle dies with its launcher;
* the server ignores SIGINT and SIGTERM (a terminal Ctrl-C reaches the whole process group:
  the vehicles must still find their parent alive to hand their summaries over); each child
  restores the default actions before it runs the vehicle;
* the vehicles stay in the launcher's process group; the server reaps each at once (a pidfd
  per child) and reports its exit status, which the launcher's :class:`ForkedVehicle` (a
  ``subprocess.Popen`` look-alike: ``pid``, ``poll``, ``wait``, ``send_signal``, ``kill``)
  holds the moment it arrives.

Protocol (one JSON line each way): the launcher writes ``{"argv": [...], "log": PATH|null}``;
the server answers ``{"started": PID}`` (or ``{"error": TEXT}``) and later
``{"exit": PID, "code": RC}`` (negative: killed by that signal, as ``Popen.returncode``).
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

#: ``exec``: every vehicle is its own interpreter; ``fork``: forked from the fork server.
SPAWN_ENV = "REFSWARM_SPAWN"
#: How long the launcher waits for the server to import the vehicle's modules.
SERVER_START_S = 60.0


def spawn_mode() -> str:
    """``fork`` or ``exec`` (``REFSWARM_SPAWN``; fork by default where there is ``os.fork``
    and ``os.pidfd_open``, i.e. Linux)."""
    mode = os.environ.get(SPAWN_ENV, "").strip().lower()
    if mode in ("exec", "fork"):
        return mode if mode == "exec" or _can_fork() else "exec"
    return "fork" if _can_fork() else "exec"


def _can_fork() -> bool:
    return sys.platform.startswith("linux") and hasattr(os, "pidfd_open")


# ------------------------------------------------------------------ the server process


def _preload() -> None:
    """Import what every vehicle imports (the modules of ``refswarm vehicle``)."""
    import numpy.random  # noqa: F401 - imported while a vehicle is built
    import zenoh  # noqa: F401 - the bindings only; no session, so no runtime threads yet

    import refswarm.comms.zenoh_security  # noqa: F401
    import refswarm.comms.zenoh_session  # noqa: F401
    import refswarm.comms.zenoh_transport  # noqa: F401
    import refswarm.missions.build  # noqa: F401
    import refswarm.missions.cli  # noqa: F401
    import refswarm.missions.loader  # noqa: F401
    import refswarm.missions.mavlink_run  # noqa: F401
    import refswarm.missions.records  # noqa: F401
    import refswarm.missions.runner  # noqa: F401
    import refswarm.missions.vehicle_process  # noqa: F401
    import refswarm.missions.wire  # noqa: F401


def _threads() -> int:
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return threading.active_count()


def _child(argv: list[str], log: str | None, close: list[int]) -> None:
    """In the forked child: become ``refswarm vehicle ARGV`` (never returns)."""
    rc = 3
    try:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        out = os.open(log or os.devnull, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        nul = os.open(os.devnull, os.O_RDONLY)
        os.dup2(nul, 0)  # in place of the command pipe,
        os.dup2(out, 1)  # of the report pipe (the launcher sees the server's end only)
        os.dup2(out, 2)
        for fd in {out, nul, *close} - {0, 1, 2}:
            try:
                os.close(fd)
            except OSError:
                pass
        _name(argv)
        from refswarm.missions.cli import main

        rc = int(main(list(argv)))
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 2
    except KeyboardInterrupt:
        rc = 130
    except BaseException as exc:  # noqa: BLE001 - the child must never return to the loop
        try:
            print(f"refswarm vehicle: internal error: {type(exc).__name__}: {exc}", flush=True)
        except BaseException:  # noqa: BLE001, S110
            pass
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(rc)


def _name(argv: list[str]) -> None:
    """Name the thread ``refswarm-v<ID>`` (what ``ps -o comm`` and ``top`` show)."""
    try:
        vid = argv[argv.index("--id") + 1]
        import ctypes

        ctypes.CDLL(None).prctl(15, f"refswarm-v{vid}".encode()[:15], 0, 0, 0)  # PR_SET_NAME
    except (ValueError, IndexError, OSError, AttributeError):
        pass


def serve(cmd_in: int = 0, rep_out: int = 1) -> int:
    """The server's loop: fork a vehicle per command, report starts and exits; returns when
    the command pipe closes (the launcher is done or gone)."""
    from refswarm.missions.lifetime import PARENT_ENV, die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    die_with_parent(signal.SIGKILL)  # armed before exec already; this closes the race
    os.environ[PARENT_ENV] = str(os.getpid())  # the vehicles' parent is this process
    os.environ.setdefault("REFSWARM_KERNELS", "auto")
    _preload()
    import gc

    gc.collect()
    gc.freeze()  # the collector then leaves the shared pages alone in the children

    def report(msg: dict) -> None:
        data = (json.dumps(msg) + "\n").encode()
        while data:
            data = data[os.write(rep_out, data) :]

    report({"ready": os.getpid(), "threads": _threads()})
    children: dict[int, int] = {}  # pidfd -> pid
    ready = select.poll()  # (not select(): no limit on the descriptors' numbers)
    ready.register(cmd_in, select.POLLIN)
    buf = b""
    while True:
        readable = [fd for fd, _ in ready.poll()]
        for fd in readable:
            if fd in children:
                ready.unregister(fd)
                pid = children.pop(fd)
                os.close(fd)
                _, status = os.waitpid(pid, 0)
                report({"exit": pid, "code": os.waitstatus_to_exitcode(status)})
        if cmd_in not in readable:
            continue
        chunk = os.read(cmd_in, 65536)
        if not chunk:
            return 0  # the launcher closed the pipe or died: the vehicles die with us
        buf += chunk
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            try:
                cmd = json.loads(line)
                argv = [str(a) for a in cmd["argv"]]
                log = cmd.get("log")
            except (ValueError, KeyError, TypeError):
                report({"error": "malformed command"})
                continue
            if _threads() != 1:
                report({"error": f"the fork server has {_threads()} threads: cannot fork"})
                continue
            pid = os.fork()
            if pid == 0:
                _child(argv, log, [cmd_in, rep_out, *children])
            fd = os.pidfd_open(pid)
            children[fd] = pid
            ready.register(fd, select.POLLIN)
            report({"started": pid})


def main() -> int:
    try:
        return serve()
    except KeyboardInterrupt:
        return 130


# ------------------------------------------------------------------ the launcher's side


class ForkedVehicle:
    """A vehicle process forked by the server, as the launcher sees it (the parts of
    ``subprocess.Popen`` it uses)."""

    def __init__(self, pid: int, args: list[str]) -> None:
        self.pid = pid
        self.args = args
        self.returncode: int | None = None
        self._done = threading.Event()
        try:  # a handle on this very process (a pid could be reused once it is reaped)
            self.pidfd: int | None = os.pidfd_open(pid)
        except OSError:
            self.pidfd = None  # gone already: the server reports its exit

    def _exited(self, code: int) -> None:
        if self.returncode is None:
            self.returncode = int(code)
        self._done.set()

    def poll(self) -> int | None:
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if not self._done.wait(timeout):
            raise subprocess.TimeoutExpired(self.args, timeout)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.returncode is None and self.pidfd is not None:
            try:
                signal.pidfd_send_signal(self.pidfd, sig)
            except (ProcessLookupError, OSError):
                pass

    def close(self) -> None:
        if self.pidfd is not None and self._done.is_set():
            os.close(self.pidfd)
            self.pidfd = None

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class VehicleServer:
    """The launcher's handle on its fork server: start it, fork vehicles, see them exit."""

    def __init__(self, python: str, env: dict, run_id: str, log: Path | None = None) -> None:
        from refswarm.missions.lifetime import death_signal_preexec

        cmd = [python, "-m", "refswarm.missions.vehicle_server", "--run-id", run_id]
        out = open(log, "w") if log is not None else subprocess.DEVNULL  # noqa: SIM115
        try:
            self.proc = subprocess.Popen(
                cmd,
                env=env,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=out,
                cwd=os.getcwd(),
                preexec_fn=death_signal_preexec(signal.SIGKILL),
            )
        finally:
            if out is not subprocess.DEVNULL:
                out.close()
        self.vehicles: dict[int, ForkedVehicle] = {}
        self._lock = threading.Lock()
        self._answers: list[dict] = []
        self._answered = threading.Condition(self._lock)
        self._gone = False
        self._argv: list[str] = []
        self._reader = threading.Thread(target=self._read, name="refswarm-forks", daemon=True)
        self._reader.start()
        hello = self._answer(SERVER_START_S)
        if hello is None or "ready" not in hello:
            self.close()
            raise RuntimeError(f"the vehicle fork server did not start: {hello}")
        self.threads = hello.get("threads")

    def _read(self) -> None:
        for raw in self.proc.stdout:
            try:
                msg = json.loads(raw)
            except ValueError:
                continue
            if "exit" in msg:
                with self._lock:
                    v = self.vehicles.get(int(msg["exit"]))
                if v is not None:
                    v._exited(int(msg["code"]))
                continue
            with self._answered:
                if "started" in msg:  # known here before its exit can be read
                    v = ForkedVehicle(int(msg["started"]), self._argv)
                    self.vehicles[v.pid] = v
                    msg["vehicle"] = v
                self._answers.append(msg)
                self._answered.notify_all()
        # The server is gone: its vehicles die with it (SIGTERM), but their exit status goes
        # to whoever adopts them.  Each counts as exited once its process is really gone.
        with self._answered:
            self._gone = True
            self._answered.notify_all()
            left = [v for v in self.vehicles.values() if v.returncode is None]
        pending = {v.pidfd: v for v in left if v.pidfd is not None}
        for v in left:
            if v.pidfd is None:  # no handle on it: it was gone when it was registered
                v._exited(-signal.SIGTERM)
        gone = select.poll()
        for fd in pending:
            gone.register(fd, select.POLLIN)
        while pending:
            for fd, _ in gone.poll():
                gone.unregister(fd)
                pending.pop(fd)._exited(-signal.SIGTERM)

    def _answer(self, timeout: float) -> dict | None:
        end = time.monotonic() + timeout
        with self._answered:
            while not self._answers and not self._gone:
                if not self._answered.wait(max(0.0, end - time.monotonic())):
                    break
            return self._answers.pop(0) if self._answers else None

    def spawn(self, argv: list[str], log: Path | None) -> ForkedVehicle:
        """Fork ``refswarm vehicle ARGV`` (``argv`` starts with ``vehicle``), output to
        ``log``.  RuntimeError if the server cannot."""
        line = json.dumps({"argv": list(argv), "log": str(log) if log is not None else None})
        try:
            with self._lock:  # one command at a time: its answer is the next one
                self._argv = list(argv)
                self.proc.stdin.write(line.encode() + b"\n")
                self.proc.stdin.flush()
                end = time.monotonic() + SERVER_START_S
                while not self._answers and not self._gone:
                    if not self._answered.wait(max(0.0, end - time.monotonic())):
                        break
                msg = self._answers.pop(0) if self._answers else None
                if msg is not None and "vehicle" in msg:
                    return msg["vehicle"]
        except (BrokenPipeError, OSError) as exc:
            raise RuntimeError(f"the vehicle fork server is gone: {exc}") from None
        raise RuntimeError(f"the vehicle fork server could not fork: {msg}")

    def close(self, timeout: float = 2.0) -> None:
        """Close the command pipe (the server leaves; any vehicle left dies with it)."""
        try:
            if self.proc.stdin is not None and not self.proc.stdin.closed:
                self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self._reader.join(5.0)
        for v in self.vehicles.values():
            v.close()


if __name__ == "__main__":
    sys.exit(main())
