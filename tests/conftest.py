"""Session set-up: the kernels' ahead-of-time module is built once, before any test.

Every test that launches vehicle processes would otherwise find it missing on a fresh machine
and build it inside its own time limits (about a minute of compiling); under pytest-xdist
two workers would build it side by side.  This runs in the controller, before the workers
start; with the build present it only looks for the file.
"""

from __future__ import annotations


def pytest_configure(config) -> None:
    if hasattr(config, "workerinput"):  # an xdist worker: the controller has built it
        return
    from refswarm.dynamics.compiled import ensure_aot

    ensure_aot()
