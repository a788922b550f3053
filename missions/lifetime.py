"""How long a vehicle process lives: tied to its launcher, never outliving it.

A light module (standard library only), so that ``refswarm vehicle`` can arm the parent-death
signal before its heavy imports: a launcher killed while its vehicles are still starting
takes them with it at once (docs/control-plane.md).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

#: The launcher's pid, in the environment of the vehicles it starts.
PARENT_ENV = "REFSWARM_PARENT_PID"
#: A vehicle that has heard its launcher once leaves after this long without an
#: authenticated launcher message (the launcher beats every :data:`BEAT_S`).
WATCHDOG_S = 2.0
WATCHDOG_CONFIRM_S = 0.5
BEAT_S = 0.25
_PR_SET_PDEATHSIG = 1


def start_timeout(n_vehicles: int, given: float | None = None) -> float:
    """Seconds the launcher waits for every vehicle to join: ``given``, or 30 s plus 3 s per
    vehicle (64 processes starting together took 125 s on 2 cores at a load average of 50).
    A vehicle that has never heard its launcher leaves after the same time."""
    return float(given) if given is not None else 30.0 + 3.0 * n_vehicles


def _arm_death_signal(sig: int = signal.SIGTERM):
    """A function that asks the kernel for ``sig`` at the parent's death (Linux ``prctl``)
    and returns True if it took; None where there is no such call.  The libc handle is
    opened here, so the function itself only calls ``prctl`` (safe between fork and exec)."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    sig = int(sig)

    def arm() -> bool:
        return prctl(_PR_SET_PDEATHSIG, sig, 0, 0, 0) == 0

    return arm


def die_with_parent(sig: int = signal.SIGTERM) -> bool:
    """``sig`` to this process when the launcher that started it dies (Linux ``prctl``).

    True if armed.  Closes the race with a parent that died before the call by comparing
    ``getppid()`` with :data:`PARENT_ENV`.  Called first thing, while SIGTERM still has its
    default action, a launcher's death ends a starting vehicle at once."""
    arm = _arm_death_signal(sig) if os.environ.get(PARENT_ENV) else None
    if arm is None or not arm():
        return False
    if parent_gone():
        os.kill(os.getpid(), sig)  # orphaned already
    return True


def death_signal_preexec(sig: int = signal.SIGTERM):
    """For ``subprocess.Popen(preexec_fn=...)`` on Linux: a function that arms the
    parent-death signal (``sig``) in the child between fork and exec (it survives exec), so a vehicle
    dies with its launcher even before its interpreter has started; None elsewhere."""
    return _arm_death_signal(sig)


def watches_its_launcher() -> bool:
    """True when silence is this vehicle's only sign of its launcher's death (started by
    hand, or on another machine).  A vehicle that its launcher started here knows better: it
    dies with it (the parent-death signal), so while its parent lives a silent launcher is a
    slow one (a loaded machine), and the vehicle waits instead of leaving."""
    return not os.environ.get(PARENT_ENV) or parent_gone()


def parent_gone() -> bool:
    """True when this process was started by a launcher (:data:`PARENT_ENV`) that is gone."""
    parent = os.environ.get(PARENT_ENV)
    return bool(parent) and str(os.getppid()) != parent.strip()


@contextmanager
def signals_deferred() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block has finished, then take their course.

    Around the writing of a run directory: a Ctrl-C there (a terminal's second one, say) ends
    the program after ``score.json`` is complete, not half-way through it.  Outside the main
    thread, where handlers cannot be set, the block runs as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, lambda signum, frame: came.append(signum))
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        for sig in dict.fromkeys(came):
            handler = old[sig]
            if callable(handler):
                handler(sig, None)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), sig)


__all__ = [
    "BEAT_S",
    "PARENT_ENV",
    "WATCHDOG_CONFIRM_S",
    "WATCHDOG_S",
    "death_signal_preexec",
    "die_with_parent",
    "parent_gone",
    "signals_deferred",
    "start_timeout",
    "watches_its_launcher",
]
