"""A 64-vehicle team, one process per vehicle over Zenoh, on this 2-core machine (issue 12):
every vehicle joins, none is declared lost, the spacing decision reaches all 64 replicas at
the same tick, every replica holds the same bits, and each process stays lean (no numba,
LLVM, python-control, matplotlib or scoring code imported: the kernels come from the
ahead-of-time module the launcher built)."""

import ast
import os

import numpy as np
import pytest
import yaml
import zenoh  # noqa: E402,F401  (a hard dependency: a broken install fails, never skips)

from refswarm.missions.launcher import LaunchOptions, run_processes, start_timeout  # noqa: E402
from refswarm.missions.records import history_digest  # noqa: E402
from refswarm.missions.scoring import canonical, score  # noqa: E402
from tests.missions.test_zenoh_runs import vehicle_processes  # noqa: E402

N = 64


def ideal_team(n: int, duration_s: float) -> dict:
    """``n`` ideal vehicles on a line survey; the Master widens the spacing at 1 s."""
    side = int(np.ceil(np.sqrt(n)))
    vehicles = [{"id": i + 1} for i in range(n)]
    vehicles[0]["role"] = "master"
    return {
        "name": f"scale-{n}-ideal",
        "duration_s": duration_s,
        "seed": 12,
        "team": {
            "kind": "ideal",
            "vehicles": vehicles,
            "initial": {"spread_radius": 1.2 * side, "min_spacing": 1.0},
        },
        "trajectories": {"line": {"type": "line", "origin": [0, 0], "velocity": [0.5, 0]}},
        "tasks": [
            {"number": 1, "name": "survey", "actions": [{"vehicles": "all", "trajectory": "line"}]},
            {"number": 2, "name": "wider", "actions": [{"beta": 2.0, "ramp_s": 1.0}]},
        ],
        "rules": [{"at_s": 1.0, "task": 2, "lead_s": 0.5}],
        "link": {"delay_s": 0.1},
    }


def test_start_timeout_scales_with_the_team():
    assert start_timeout(4) < start_timeout(64)
    assert start_timeout(64) >= 200.0  # 64 processes starting on 2 loaded cores
    assert start_timeout(64, 10.0) == 10.0  # an explicit timeout is kept


@pytest.mark.slow
def test_64_ideal_vehicles_over_zenoh_none_lost_and_replicas_identical(tmp_path):
    path = tmp_path / "scale-64.yaml"
    path.write_text(yaml.safe_dump(ideal_team(N, 3.0)))
    logs = tmp_path / "logs"
    res, fig = run_processes(path, None, LaunchOptions(log_dir=logs))
    assert vehicle_processes(fig["run_id"]) == []
    assert fig["kernels"] == "aot"
    # on a failure: the lost vehicles' own logs, the fork server's and the launcher's clock
    # figures (the false losses of a dropped Zenoh message: docs/performance.md)
    lost = [f"vehicle-{v}.log" for v in fig["vehicles_crashed"]] + ["fork-server.log"]
    tails = {n: (logs / n).read_text()[-1500:] for n in lost if (logs / n).exists()}
    clock = {k: v for k, v in fig.items() if k in ("clock", "batch_ticks", "spawn", "lost_at")}
    assert fig["vehicles_crashed"] == [], (fig["lost_because"], clock, tails)
    assert fig["clock"]["zenoh_links_closed"] == []  # no Zenoh link closed while it ran
    assert not fig["interrupted"]
    scn = res.scenario
    assert len(scn.vehicles) == N
    assert all(v.have_summary and not v.lost for v in scn.vehicles)
    assert scn.failures == {} or all(not ids for ids in scn.failures.values())
    # the decision of 1.0 s (lead 0.5 s) applied by every vehicle, at one tick
    ticks = {tuple(sorted({a.stamp for a in v.applied})) for v in scn.vehicles}
    assert len(ticks) == 1 and len(next(iter(ticks))) == 1
    # every replica holds the same bits (the compiled kernel is one code in every process):
    # each summary carries the SHA-256 of its replica history, equal to the canonical one's,
    # so no vehicle was asked for its history (616 kB each) and the summaries stay small
    spans = {(v.replica.k0, v.replica.k) for v in scn.vehicles}
    assert len(spans) == 1
    k0, k1 = spans.pop()
    assert k1 - k0 >= 100  # at least the last second of the run
    canon = canonical(res)[0]
    assert {v.replica.digest for v in scn.vehicles} == {history_digest(canon.history(k0, k1))}
    assert fig["clock"]["histories_asked"] == []
    assert max(fig["clock"]["summary_bytes"]) < 16_000
    sc, _ = score(res)
    assert sc["metrics"]["vehicles_lost"] == 0
    assert sc["metrics"]["stale_decisions"] == 0
    # lean processes: each vehicle's footprint line (missions/vehicle_process.py)
    prints = []
    for log in sorted(logs.glob("vehicle-*.log")):
        line = next(x for x in log.read_text().splitlines() if ": footprint " in x)
        prints.append(ast.literal_eval(line.split(": footprint ", 1)[1]))
    assert len(prints) == N
    assert all(p["heavy_modules"] == [] for p in prints)
    assert max(p["ready_rss_mb"] for p in prints) < 100.0  # about 80 MB (JIT: about 180 MB)


def test_a_vehicle_process_imports_no_plotting_design_scoring_or_jit(tmp_path):
    """Build one vehicle as ``refswarm vehicle`` does, with the AOT kernels, and step it."""
    import subprocess
    import sys

    from refswarm.dynamics.compiled import AOT_ENV, ensure_aot

    built = ensure_aot()
    assert built is not None
    path = tmp_path / "four.yaml"
    path.write_text(yaml.safe_dump(ideal_team(4, 1.0)))
    code = f"""
import sys
from refswarm.missions.vehicle_process import HEAVY_MODULES, run_vehicle
from refswarm.missions.build import Overrides, build
from refswarm.missions.loader import load
from refswarm.comms.zenoh_transport import ZenohTransport
from refswarm.missions.runner import tick_truth
from refswarm.dynamics.compiled import aot_active
m, lines, _ = load({str(path)!r})
scn = build(m, lines, {str(path)!r}, Overrides(), only={{1}})
v = scn.vehicles[0]
for _ in range(20):
    v.replica.step()
print(aot_active(), [x for x in HEAVY_MODULES if x in sys.modules])
"""
    env = dict(os.environ, **{AOT_ENV: str(built)})
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[-2] == "True []"
