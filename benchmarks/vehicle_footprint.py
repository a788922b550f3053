"""Vehicle-process footprint (issue 12): start-up time, RSS and PSS of ``refswarm vehicle``
processes as the launcher starts them, and the launcher's time to get the team ready.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 nice -n 10 python benchmarks/vehicle_footprint.py [-n 64] [--spawn exec fork]

For each spawn mode (``REFSWARM_SPAWN``) it runs ``n`` ``ideal`` vehicles for a short mission
and prints: ``join`` (launcher: first vehicle started to every vehicle ready), each vehicle's
``ready_s`` (its own process creation to ``ready``, from its footprint line), RSS at ready
and its peak up to the end of the run (``VmHWM``, before the summary), and, read by this script from ``/proc/PID/smaps_rollup`` once every vehicle is ready, RSS
and PSS (proportional set size: a page shared by k processes counts 1/k in each).  With
``fork`` the vehicles share the pages of the imported modules copy-on-write, so RSS
over-counts them and PSS is the per-vehicle cost of the team.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from scale import footprints  # noqa: E402

from refswarm.missions.build import Overrides  # noqa: E402
from refswarm.missions.launcher import LaunchOptions, run_processes  # noqa: E402
from tests.missions.test_scale import ideal_team  # noqa: E402


def smaps_mb(pid: int) -> tuple[float, float]:
    """(RSS, PSS) of a process in MB from ``/proc/PID/smaps_rollup``; NaN if gone."""
    rss = pss = float("nan")
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Rss:"):
                rss = int(line.split()[1]) / 1024
            elif line.startswith("Pss:"):
                pss = int(line.split()[1]) / 1024
    except OSError:
        pass
    return rss, pss


def one(n: int, spawn: str, duration: float) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="refswarm-footprint-"))
    path = tmp / f"ideal-{n}.yaml"
    path.write_text(yaml.safe_dump(ideal_team(n, duration)))
    mem: list[tuple[float, float]] = []

    def on_started(team) -> None:
        mem.extend(smaps_mb(p.pid) for p in team.procs.values())

    saved = os.environ.get("REFSWARM_SPAWN")
    os.environ["REFSWARM_SPAWN"] = spawn
    try:
        t0 = time.perf_counter()
        res, fig = run_processes(
            path, Overrides(), LaunchOptions(log_dir=tmp / "logs"), on_started=on_started
        )
        total = time.perf_counter() - t0
    finally:
        if saved is None:
            os.environ.pop("REFSWARM_SPAWN", None)
        else:
            os.environ["REFSWARM_SPAWN"] = saved
    fp = footprints(tmp / "logs")
    ready = [p["ready_s"] for p in fp]
    rss_ready = [p["ready_rss_mb"] for p in fp]
    rss_peak = [p["peak_rss_mb"] for p in fp]
    rss = [m[0] for m in mem]
    pss = [m[1] for m in mem]
    heavy = sorted({m for p in fp for m in p["heavy_modules"]})

    def st(xs) -> str:
        return f"median {statistics.median(xs):5.2f} max {max(xs):5.2f}" if xs else "n/a"

    print(
        f"{spawn:5s} n={n:3d}: join {fig['join_s']:5.1f} s (total {total:5.1f} s, lost "
        f"{len(fig['vehicles_crashed'])}, spawn {fig.get('spawn', 'exec')}) | ready_s {st(ready)}"
        f" | RSS MB at ready {st(rss_ready)}, peak {st(rss_peak)} | after join: RSS MB {st(rss)}, PSS MB {st(pss)}"
        f" (team PSS {sum(pss):6.0f} MB) | heavy {heavy}",
        flush=True,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, nargs="+", default=[64])
    ap.add_argument("--spawn", nargs="+", default=["exec", "fork"])
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--rounds", type=int, default=1)
    a = ap.parse_args()
    for _ in range(a.rounds):
        for n in a.n:
            for spawn in a.spawn:
                one(n, spawn, a.duration)


if __name__ == "__main__":
    main()
