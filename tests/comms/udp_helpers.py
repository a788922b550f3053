"""Shared by the MAVLink tests (a unique module name: ``conftest`` is ambiguous across folders)."""

from __future__ import annotations

import asyncio
import importlib
import importlib.util
import os
import random
import shutil
import socket
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: how the README's test command installs MAVProxy (not in the test extra: its declared
#: map/3-D dependencies are not needed headless)
MAVPROXY_INSTALL = "pip install --no-deps mavproxy pyserial pynmeagps defusedxml"


def _missing(what: str, how: str) -> None:
    """Fail under CI (the README's test command installs it), skip with the truth otherwise."""
    if os.environ.get("CI"):
        pytest.fail(f"{what} is required when CI is set; the README's test command runs {how}")
    pytest.skip(f"{what} is not installed here; the README's test command runs {how}")


def installed_script(name: str, package: str) -> str | None:
    """A console script of ``package``: next to this interpreter, else in the ``bin`` of the
    environment that holds the package (a venv that reads its packages through a .pth)."""
    here = shutil.which(name, path=os.path.dirname(sys.executable))
    if here is not None:
        return here
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.origin:
        return None
    # <prefix>/lib/pythonX.Y/site-packages/<package>/__init__.py -> <prefix>/bin/<name>
    candidate = Path(spec.origin).resolve().parents[4] / "bin" / name
    return str(candidate) if candidate.is_file() else None


def mavproxy_script() -> str:
    """MAVProxy's ``mavproxy.py`` (run as ``python mavproxy.py``)."""
    path = installed_script("mavproxy.py", "MAVProxy")
    if path is None:
        _missing("MAVProxy (mavproxy.py)", f"`{MAVPROXY_INSTALL}`")
    return path


def mavsdk_module():
    """The MAVSDK 4.x binding (in the ``test`` extra)."""
    try:
        return importlib.import_module("mavsdk")
    except ImportError:
        _missing("MAVSDK (mavsdk)", "`pip install '.[test]'`, whose test extra holds mavsdk")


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
