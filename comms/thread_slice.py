"""A short scheduler slice for the threads that carry messages (Linux 6.12+, no privilege).

A message crosses several thread wake-ups (the sender's Zenoh tx thread, the router's rx and
tx threads, the receiver's rx thread and its pump thread).  Linux's EEVDF scheduler runs a
woken thread only when its *virtual deadline* (its virtual runtime plus its slice, weighted
by its ``nice``) is the earliest of the eligible threads, so on a loaded machine a woken
thread with the default slice (0.7-3 ms) waits behind many others, and a ``nice`` one much
longer.  A thread may ask for a shorter slice for itself or for the threads of its own
process (``sched_setattr`` with ``SCHED_OTHER`` and ``sched_runtime``; kernels since 6.12,
no capability needed; the share of the CPU it gets does not change, only how soon it runs
once woken): that is what the threads carrying messages do here, and the computing threads
keep the default slice.  Elsewhere (another OS, an older kernel) nothing changes.

:data:`SLICE_ENV` sets the slice in microseconds; ``0`` leaves every thread's slice alone.
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

#: Environment: the slice (us) of the threads carrying messages; ``0``: the kernel's default.
SLICE_ENV = "REFSWARM_LINK_SLICE_US"
#: The kernel's shortest slice (0.1 ms): a Zenoh or pump thread's work per wake-up is shorter.
DEFAULT_SLICE_US = 100
#: Name prefixes of Zenoh's runtime threads (``zenoh-runtime``: acceptor, application,
#: network, rx, tx pools).
ZENOH_THREAD_PREFIXES = ("acc-", "app-", "net-", "rx-", "tx-")

_SYSCALLS = {"x86_64": (314, 315), "aarch64": (274, 275)}  # sched_setattr, sched_getattr


class _SchedAttr(ctypes.Structure):
    _fields_ = [
        ("size", ctypes.c_uint32),
        ("sched_policy", ctypes.c_uint32),
        ("sched_flags", ctypes.c_uint64),
        ("sched_nice", ctypes.c_int32),
        ("sched_priority", ctypes.c_uint32),
        ("sched_runtime", ctypes.c_uint64),
        ("sched_deadline", ctypes.c_uint64),
        ("sched_period", ctypes.c_uint64),
        ("sched_util_min", ctypes.c_uint32),
        ("sched_util_max", ctypes.c_uint32),
    ]


def _syscalls() -> tuple | None:
    if not sys.platform.startswith("linux"):
        return None
    nums = _SYSCALLS.get(platform.machine())
    if nums is None:
        return None
    try:
        return ctypes.CDLL(None, use_errno=True), *nums
    except OSError:
        return None


_SYS = _syscalls()


def slice_us() -> int:
    """The slice asked for by :data:`SLICE_ENV` (us; 0 = leave the default)."""
    try:
        return max(0, int(os.environ.get(SLICE_ENV, DEFAULT_SLICE_US)))
    except ValueError:
        return DEFAULT_SLICE_US


def get_slice_ns(tid: int) -> int | None:
    """Thread ``tid``'s slice (ns) as the kernel reports it, or None where it cannot say."""
    attr = _get_attr(tid)
    return None if attr is None else int(attr.sched_runtime)


def _get_attr(tid: int):
    """Thread ``tid``'s ``sched_attr``, or None where the kernel cannot say."""
    if _SYS is None:
        return None
    libc, _, get = _SYS
    attr = _SchedAttr()
    if libc.syscall(get, int(tid), ctypes.byref(attr), ctypes.sizeof(attr), 0) != 0:
        return None
    return attr


def set_slice_ns(tid: int, ns: int) -> bool:
    """Ask for slice ``ns`` (0: the default) for thread ``tid`` of this process, keeping its
    policy (``SCHED_OTHER`` only) and ``nice``.  True if the kernel accepted it."""
    attr = _get_attr(tid)
    if attr is None:
        return False
    libc, set_, _ = _SYS
    if attr.sched_policy != 0:  # SCHED_OTHER only: never touch a batch, idle or RT thread
        return False
    attr.size = ctypes.sizeof(attr)
    attr.sched_flags = 0
    attr.sched_runtime = int(ns)
    return libc.syscall(set_, int(tid), ctypes.byref(attr), 0) == 0


def custom_slices_supported() -> bool:
    """Whether this kernel takes a slice a thread asks for (probed on a scratch thread)."""
    seen: list[bool] = []

    def probe() -> None:
        tid = threading.get_native_id()
        seen.append(set_slice_ns(tid, 100_000) and get_slice_ns(tid) == 100_000)

    t = threading.Thread(target=probe, name="slice-probe")
    t.start()
    t.join()
    return bool(seen and seen[0])


@contextmanager
def short_slice(enabled: bool = True) -> Iterator[None]:
    """The calling thread runs with the short slice inside the block (if ``enabled``), and
    gets its own slice back after it: every thread created inside (Zenoh's runtime threads,
    pump threads) inherits the short one."""
    us = slice_us() if enabled else 0
    tid = threading.get_native_id()
    before = get_slice_ns(tid) if us else None
    changed = before is not None and set_slice_ns(tid, us * 1000)
    try:
        yield
    finally:
        if changed:
            set_slice_ns(tid, before)


def shorten_zenoh_threads() -> int:
    """Give every Zenoh runtime thread of this process the short slice (threads a runtime
    made after :func:`short_slice` ended); the number of threads changed."""
    us = slice_us()
    if not us or _SYS is None:
        return 0
    n = 0
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return 0
    for tid in tids:
        try:
            with open(f"/proc/self/task/{tid}/comm") as f:
                name = f.read().strip()
        except OSError:
            continue
        if name.startswith(ZENOH_THREAD_PREFIXES) and get_slice_ns(int(tid)) != us * 1000:
            n += int(set_slice_ns(int(tid), us * 1000))
    return n
