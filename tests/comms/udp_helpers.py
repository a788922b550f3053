"""Shared by the MAVLink tests (a unique module name: ``conftest`` is ambiguous across folders)."""

from __future__ import annotations

import asyncio
import random
import socket
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def free_udp_port() -> int:
    """A UDP port that was free a moment ago (bound to port 0, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_block(n: int) -> int:
    """The first of ``n`` consecutive UDP ports that were free a moment ago."""
    rng = random.Random()
    for _ in range(50):
        base = rng.randrange(20000, 60000)
        socks = []
        try:
            for k in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no block of free UDP ports")


async def first_item(gen, timeout: float = 5.0):
    """The first item of an async generator (a MAVSDK stream), or TimeoutError."""

    async def take():
        async for item in gen:
            return item

    return await asyncio.wait_for(take(), timeout)


def script(name: str) -> str | None:
    """A console script (``mavproxy.py``, ``mavlogdump.py``) beside this interpreter or in the
    environment pymavlink is installed in (the base venv the worktree's venv reads)."""
    import os
    import shutil
    import sys

    import pymavlink

    bins = [os.path.dirname(sys.executable)]
    bins.append(os.path.join(os.path.dirname(pymavlink.__file__).split("/lib/")[0], "bin"))
    return shutil.which(name, path=os.pathsep.join(bins))
