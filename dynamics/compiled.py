"""The compiled kernels of refswarm: one numba source, two ways to run it (``docs/determinism.md``).

* :func:`kernel` marks a hot-path function.  Normally it is numba's ``njit`` with the
  determinism flags (no ``fastmath``: no reassociation, no FMA contraction; no ``parallel``;
  ``cache=True``: compiled once, then loaded from ``__pycache__``).
* :func:`export` also names a kernel as an entry point of the *ahead-of-time* module: the same
  functions compiled once by ``numba.pycc`` into a plain extension module for the generic
  x86-64 (or the host family's generic) target.  A vehicle process started with
  ``REFSWARM_KERNELS=<directory>`` imports that module and never imports numba (or LLVM):
  about 1 MB instead of about 110 MB of resident memory, and no compilation or cache load at
  start-up.  :func:`ensure_aot` builds it (the launcher calls it before it starts vehicles,
  printing "compiling kernels, once").

The module's name carries a digest of the kernel sources and of the numba, Python and numpy
versions, so an edited kernel is never run from a stale build.  The AOT and JIT code of the
same source give the same bits (measured and pinned by the tests; the determinism note says
why and under which conditions).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

#: Environment variable naming the directory of the ahead-of-time kernel module.
AOT_ENV = "REFSWARM_KERNELS"
#: Its value for "the default build directory if it holds a build, else the JIT".
AOT_AUTO = "auto"
#: Modules that hold kernels (imported by :func:`ensure_aot` to collect the exports).
KERNEL_MODULES = (
    "refswarm.dynamics.trajectory_kernel",
    "refswarm.dynamics.team_reference",
    "refswarm.agents.control.compensator_kernel",
    "refswarm.agents.control.observers.double_integrator",
    "refswarm.agents.pointmass_tick",
    "refswarm.agents.closed_loop_kernel",
    "refswarm.agents.auv_tick",
    "refswarm.agents.quadrotor_tick",
)
_EXPORTS: dict[str, tuple[str, Callable]] = {}
_AOT = None


def _numba_version() -> str:
    """numba's version from its ``dist-info`` folder, without importing numba and without
    ``importlib.metadata`` (which scans every path entry: 0.1-0.15 s of each vehicle's
    start-up); ``importlib.metadata`` only if the folder is not next to the package."""
    spec = importlib.util.find_spec("numba")
    if spec is None or spec.origin is None:
        return "none"
    site = Path(spec.origin).parent.parent
    found = sorted(site.glob("numba-*.dist-info"))
    if len(found) == 1:
        return found[0].name[len("numba-") : -len(".dist-info")]
    try:
        from importlib.metadata import version

        return version("numba")
    except Exception:  # noqa: BLE001 - numba absent: no AOT build to match anyway
        return "none"


def _sources_digest() -> str:
    """Digest of the kernel sources and of the toolchain versions (the AOT module's name)."""
    import numpy

    h = hashlib.sha256()
    for mod in KERNEL_MODULES:
        spec = importlib.util.find_spec(mod)
        h.update(Path(spec.origin).read_bytes())
    h.update(Path(__file__).read_bytes())
    numba_version = _numba_version()
    h.update(f"{numba_version} {numpy.__version__} {sys.version} {sys.platform}".encode())
    return h.hexdigest()[:16]


def module_name() -> str:
    return f"refswarm_kernels_{_sources_digest()}"


def default_dir() -> Path:
    """Where :func:`ensure_aot` builds: ``$REFSWARM_CACHE`` or ``~/.cache/refswarm``."""
    root = os.environ.get("REFSWARM_CACHE") or Path.home() / ".cache" / "refswarm"
    return Path(root) / "kernels"


def _load_aot():
    """The AOT module named by ``REFSWARM_KERNELS``, or None (then the JIT path is used).
    ``REFSWARM_KERNELS=auto`` (what ``refswarm run``, ``vehicle`` and ``sweep`` set when it is
    unset): the build in :func:`default_dir` if there is one, else the JIT, silently."""
    directory = os.environ.get(AOT_ENV)
    if not directory:
        return None
    auto = directory == AOT_AUTO
    if auto:
        directory = str(default_dir())
    name = module_name()
    for path in sorted(Path(directory).glob(f"{name}.*")):
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            continue
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    if auto:
        return None
    print(
        f"refswarm: {AOT_ENV}={directory} holds no build of these kernels ({name}); "
        "compiling them in this process instead",
        file=sys.stderr,
    )
    return None


_AOT = _load_aot()


def aot_active() -> bool:
    """True when this process runs the ahead-of-time module (numba is not imported)."""
    return _AOT is not None


def kernel(fn: Callable | None = None, *, inline: bool = False) -> Callable:
    """``njit(cache=True)`` with the determinism flags; the plain function under AOT.

    ``@kernel(inline=True)``: numba inlines the function into its callers (``inline="always"``),
    so a call inside a loop passes no arrays (numba reference-counts every array passed to a
    compiled call).
    """
    if fn is None:
        return lambda f: kernel(f, inline=inline)
    if _AOT is not None:
        return fn
    from numba import njit

    opts = {"inline": "always"} if inline else {}
    return njit(cache=True, error_model="numpy", fastmath=False, parallel=False, **opts)(fn)


def export(name: str, signature: str) -> Callable[[Callable], Callable]:
    """Decorator (applied on top of :func:`kernel`): an AOT entry point ``name`` with the
    explicit numba ``signature`` (C-contiguous arrays).  Under AOT the decorated name is
    replaced by the compiled entry point."""

    def wrap(fn: Callable) -> Callable:
        _EXPORTS[name] = (signature, fn)
        if _AOT is not None:
            return getattr(_AOT, name)
        return fn

    return wrap


def ensure_aot(directory: Path | None = None, out=sys.stderr) -> Path | None:
    """Build the AOT kernel module into ``directory`` unless it is there; return the directory.

    Prints "compiling kernels, once" before a build (about 20-60 s).  Returns None if the
    build is impossible here (no C compiler or no ``numba.pycc``): the vehicles then
    compile with the JIT (from its cache after the first one, see :func:`warm_jit`).
    """
    import importlib
    import warnings

    directory = Path(directory or default_dir())
    name = module_name()
    if any(directory.glob(f"{name}.*")):
        return directory
    print(
        "refswarm: compiling kernels, once (about a minute; later runs load them from "
        f"{directory})",
        file=out,
        flush=True,
    )
    t0 = time.monotonic()
    try:
        for mod in KERNEL_MODULES:
            importlib.import_module(mod)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from numba.pycc import CC

            directory.mkdir(parents=True, exist_ok=True)
            tmp = directory / f"build-{os.getpid()}"
            cc = CC(name)
            cc.output_dir = str(tmp)
            cc.verbose = False
            for entry, (sig, fn) in sorted(_EXPORTS.items()):
                cc.export(entry, sig)(getattr(fn, "py_func", fn))
            cc.compile()
        for built in tmp.glob(f"{name}.*"):
            os.replace(built, directory / built.name)  # atomic: a reader sees all or nothing
        tmp.rmdir()
    except Exception as exc:  # noqa: BLE001 - any toolchain failure: fall back to the JIT
        print(f"refswarm: ahead-of-time build failed ({exc}); vehicles use the JIT", file=out)
        return None
    print(f"refswarm: kernels compiled in {time.monotonic() - t0:.0f} s", file=out, flush=True)
    return directory


def warm_jit(warmers: list[Callable[[], None]] | None = None) -> float:
    """Run every module's warm-up (JIT compile or cache load, once); the seconds it took."""
    import importlib

    t0 = time.monotonic()
    for mod in KERNEL_MODULES:
        m = importlib.import_module(mod)
        w = getattr(m, "warm_up", None)
        if w is not None:
            w()
    for w in warmers or ():
        w()
    return time.monotonic() - t0


__all__ = [
    "AOT_ENV",
    "KERNEL_MODULES",
    "aot_active",
    "default_dir",
    "ensure_aot",
    "export",
    "kernel",
    "module_name",
    "warm_jit",
]
