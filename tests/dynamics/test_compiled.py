"""The ahead-of-time module's name: the numba version read from its dist-info folder (what a
vehicle does at start-up) is the installed one, found without scanning the path with
``importlib.metadata`` (0.1-0.15 s of every vehicle's start-up)."""

import subprocess
import sys
from importlib.metadata import version


def test_numba_version_for_the_module_name_without_importlib_metadata():
    code = (
        "import sys, importlib.metadata as md\n"
        "calls = []\n"
        "md.version = lambda name: calls.append(name) or '?'\n"
        "from refswarm.dynamics import compiled\n"
        "print(compiled._numba_version(), calls)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={"REFSWARM_KERNELS": "", "PATH": "", "OPENBLAS_NUM_THREADS": "1"},
    ).stdout.split()
    assert out == [version("numba"), "[]"]
