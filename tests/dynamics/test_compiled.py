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


def test_the_jit_warm_up_of_every_kernel_module_runs_in_a_fresh_process():
    """The launcher's fallback without a C compiler (``warm_jit``) warms every module's
    kernels in a process that has imported nothing else (it once failed: the ``auv`` kind
    was not registered there)."""
    code = (
        "from refswarm.dynamics import compiled\n"
        "compiled.warm_jit()\n"
        "import sys\n"
        "print(sorted(m for m in compiled.KERNEL_MODULES if m in sys.modules) "
        "== sorted(compiled.KERNEL_MODULES))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={"REFSWARM_KERNELS": "", "PATH": "", "OPENBLAS_NUM_THREADS": "1"},
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["True"]
