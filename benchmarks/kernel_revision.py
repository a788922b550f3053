"""The team-reference kernel of an earlier git revision, loaded beside the current one, so a
benchmark times the old and the new compiled step in the same run (interleaved rounds).

``previous_step(replica, rev)`` returns a function that advances ``replica`` by one step with
the ``team_steps`` of ``rev`` (the file ``dynamics/team_reference.py`` at that revision, compiled
by numba's JIT from a temporary copy).  Same inputs as the replica's own call, minus the
arguments that revision did not have.
"""

from __future__ import annotations

import importlib.util
import inspect
import subprocess
import sys
import tempfile
from pathlib import Path

from refswarm.dynamics import compiled

ROOT = Path(__file__).resolve().parent.parent
#: The revision before the pair list (main at the start of issue 12's pair-kernel work).
BEFORE_PAIR_LIST = "32a8762"


def load(rev: str = BEFORE_PAIR_LIST):
    """The module ``dynamics/team_reference.py`` of ``rev`` (its kernels JIT-compiled)."""
    src = subprocess.run(
        ["git", "show", f"{rev}:dynamics/team_reference.py"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    path = Path(tempfile.gettempdir()) / f"refswarm_team_reference_{rev}.py"
    if not path.exists() or path.read_text() != src:
        path.write_text(src)
    saved = dict(compiled._EXPORTS)  # its @export must not replace the current entry points
    try:
        spec = importlib.util.spec_from_file_location(f"team_reference_{rev}", path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
    finally:
        compiled._EXPORTS.clear()
        compiled._EXPORTS.update(saved)
    return mod


def previous_step(replica, rev: str = BEFORE_PAIR_LIST):
    """One step of ``replica`` (advancing its tick) through ``rev``'s ``team_steps``."""
    steps = load(rev).team_steps
    nargs = len(inspect.signature(steps.py_func).parameters)

    def step() -> None:
        rep = replica
        rep._apply_due()
        M = rep.state
        if M is not rep._prog_M or M._program is not rep._prog:
            rep._load(M)
        prog = rep._prog
        args = [
            rep._hist,
            rep.k,
            1,
            rep.plan.dt,
            rep._gains,
            rep._fpar,
            rep._ramp,
            rep._S0,
            rep._S1,
            M.pair_mask,
            rep._obst,
            prog.nodes,
            prog.params,
            prog.roots,
            rep._ext,
            rep.acc,
            *rep._pairs,
        ]
        steps(*args[:nargs])
        rep.k += 1
        rep.X = rep._hist[rep.k % (rep.H + 1)]

    return step
