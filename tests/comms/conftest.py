"""Fixtures for the MAVLink tests: real-time SITL vehicles as subprocesses, always cleaned up."""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
import time

import pytest
from udp_helpers import ROOT, free_udp_port  # noqa: F401 - re-exported to the fixtures

_READY = re.compile(r"on udp ([\d.]+):(\d+)")


class Sitl:
    """A ``refswarm sitl`` subprocess: its bound port, and its exit summary once stopped."""

    def __init__(self, args: list[str]) -> None:
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "refswarm", "sitl", *args],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        line = self.proc.stdout.readline()
        m = _READY.search(line)
        if m is None:
            self.kill()
            raise RuntimeError(f"sitl did not start: {line!r} {self.proc.stderr.read()!r}")
        self.port = int(m.group(2))
        self.stdout = ""
        self.stderr = ""

    def stop(self, timeout: float = 5.0) -> int:
        """SIGTERM, wait, collect output (the summary line and stderr)."""
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            out, err = self.proc.communicate()
        self.stdout += out
        self.stderr += err
        return self.proc.returncode

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            with contextlib.suppress(Exception):
                self.proc.wait(timeout=5)


@pytest.fixture
def sitl_factory():
    """``start(args) -> Sitl``; every process started is killed at teardown, pass or fail."""
    started: list[Sitl] = []

    def start(args: list[str]) -> Sitl:
        s = Sitl(args)
        started.append(s)
        return s

    try:
        yield start
    finally:
        for s in started:
            s.kill()
        time.sleep(0.05)
