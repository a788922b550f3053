"""Every vehicle kind in a vehicle process as the launcher starts it: the ahead-of-time kernels
and the launcher's design cache, so no numba/LLVM, python-control, matplotlib or scoring code
is imported; the compiled movers give the same bits there as the JIT in this process."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from refswarm.missions.launcher import prepare_designs
from refswarm.missions.loader import load
from tests.missions.test_scale import ideal_team

KINDS = {
    "ideal": ("ideal", {}),
    "pointmass": ("pointmass", {}),
    "pointmass-position-only": ("pointmass", {"position_only": 1}),
    "quadrotor": ("quadrotor", {}),
    "auv": ("auv", {}),
}

STEP = """
import json, sys
import numpy as np
from refswarm.agents.vehicle_kinds import Setpoint
from refswarm.missions.build import Overrides, build
from refswarm.missions.loader import load


def run(path):
    m, lines, _ = load(path)
    scn = build(m, lines, path, Overrides(), only={1})
    v = scn.vehicles[0]
    mv = v.mover
    d = mv.dim
    out = []
    for k in range(40):
        t = 0.01 * k
        sp = Setpoint(mv.position() + 0.02, np.full(d, 0.3), np.full(d, 0.1 * np.sin(t)),
                      np.zeros(d))
        mv.step(sp, scn.plan.dt, sp)
        out.append(np.concatenate([mv.position(), mv.velocity()]))
    return np.stack(out)
"""


def _mission(tmp_path, name: str):
    kind, opts = KINDS[name]
    m = ideal_team(4, 1.0)
    m["team"]["kind"] = kind
    if opts:
        m["team"]["options"] = opts
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(m))
    return path


@pytest.mark.parametrize("name", sorted(KINDS))
def test_vehicle_process_of_every_kind_is_lean_and_agrees_with_the_jit(tmp_path, name):
    from refswarm.dynamics.compiled import AOT_ENV, ensure_aot
    from refswarm.missions.vehicle_process import HEAVY_MODULES

    built = ensure_aot()
    assert built is not None
    path = _mission(tmp_path, name)
    env = dict(os.environ, **{AOT_ENV: str(built)})
    env["REFSWARM_DESIGNS"] = str(tmp_path / "designs")  # fresh: solved by prepare_designs
    m, lines, _ = load(path)
    prepare_designs(m, 2, env)  # what the launcher does before it starts the vehicles
    code = (
        STEP
        + f"""
traj = run({str(path)!r})
from refswarm.dynamics.compiled import aot_active
from refswarm.missions.vehicle_process import HEAVY_MODULES
rss = [ln for ln in open("/proc/self/status") if ln.startswith("VmRSS")][0].split()[1]
print(json.dumps(dict(aot=aot_active(), heavy=[x for x in HEAVY_MODULES if x in sys.modules],
                      rss_mb=int(rss) / 1024, traj=traj.tolist())))
"""
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=180
    )
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["aot"] is True
    assert res["heavy"] == [], res["heavy"]  # nor SciPy: the designs come from the launcher
    assert res["rss_mb"] < 60.0
    assert set(HEAVY_MODULES) >= {"control", "matplotlib", "numba", "llvmlite", "scipy"}
    # the same mover here (JIT kernels, design solved in this process) gives the same bits
    ns: dict = {}
    exec(STEP, ns)  # noqa: S102 - the same stepping code in this process
    mine = ns["run"](str(path))
    assert np.array_equal(np.array(res["traj"]), mine)
    print(name, f"{res['rss_mb']:.1f} MB")


def test_vehicles_that_replay_a_late_order_and_blend_their_setpoint_stay_lean(tmp_path):
    """The Master's order is stamped 2 ticks ahead and arrives 10 ticks later: every receiver
    replays it, its own reference jumps and the setpoint blend corrects it (a matrix
    exponential, agents/vehicle.py::expm2).  No vehicle imports SciPy for that (it did: 17 MB
    and 0.25 s in each correcting vehicle) or any other heavy module."""
    import ast

    from refswarm.missions.launcher import LaunchOptions, run_processes
    from refswarm.missions.scoring import score

    m = ideal_team(4, 3.0)
    m["rules"][0]["lead_s"] = 0.02
    path = tmp_path / "late.yaml"
    path.write_text(yaml.safe_dump(m))
    logs = tmp_path / "logs"
    res, fig = run_processes(path, None, LaunchOptions(log_dir=logs))
    assert fig["vehicles_crashed"] == []
    _, log = score(res)
    assert [d["replayed"] for d in log["decisions"]] == [3]  # every receiver replayed it
    # the same run in this process: each receiver's blend formed its matrix exponential
    from refswarm.missions.build import Overrides, build
    from refswarm.missions.runner import run

    mission, lines, _ = load(path)
    ref = run(build(mission, lines, str(path), Overrides()))
    assert [v.blend._E is not None for v in ref.scenario.vehicles] == [False, True, True, True]
    prints = []
    for f in sorted(logs.glob("vehicle-*.log")):
        line = next(x for x in f.read_text().splitlines() if ": footprint " in x)
        prints.append(ast.literal_eval(line.split(": footprint ", 1)[1]))
    assert len(prints) == 4
    assert [p["heavy_modules"] for p in prints] == [[]] * 4
