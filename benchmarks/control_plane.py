"""The control plane under load: false losses, deadlines and stop times, in one run.

Prints, for a generated point-mass team of N vehicles (default 64; one process each, lockstep
over Zenoh with the embedded router's authentication and access control), with and without a
CPU hog on every core:

* vehicles declared lost (each a false loss: nobody fails in this mission) and why;
* the largest adaptive lockstep deadline the launcher used, batches, wall time;
* with ``--sigint``: the time from SIGINT of the whole process group to the end of every
  process, and whether score.json holds the collected decisions.

Run: ``OPENBLAS_NUM_THREADS=1 nice -n 10 python benchmarks/control_plane.py [--n 64] [--duration 5]``.
The issue's baseline (before this change): 37 of 64 healthy vehicles declared lost (1 s lease).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from zenoh_team import generated_team  # noqa: E402

from refswarm.missions.build import Overrides  # noqa: E402
from refswarm.missions.launcher import LaunchOptions, run_processes  # noqa: E402


@contextlib.contextmanager
def hog(n: int):
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def team_run(path: Path, duration: float, start_timeout: float) -> None:
    t = time.perf_counter()
    res, fig = run_processes(
        path, Overrides(duration_s=duration), LaunchOptions(start_timeout_s=start_timeout)
    )
    total = time.perf_counter() - t
    print(
        f"  lost {len(fig['vehicles_crashed'])} {fig['lost_because']}; "
        f"deadline max {fig['clock']['deadline_max_s']:.2f} s over {fig['clock']['batches']} "
        f"batches; clock loop {res.wall_s:.1f} s, total {total:.1f} s; "
        f"control rejections {sum(sum(c.values()) for c in fig['control_rejections'].values() if c)}"
    )


def sigint_run(path: Path, after_s: float) -> None:
    out = Path(tempfile.mkdtemp(prefix="refswarm-cp-"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "refswarm", "run", str(path), "--quiet", "--out", str(out / "r")],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    team = out / "r" / "logs" / "team.json"
    while not team.exists() and proc.poll() is None:
        time.sleep(0.05)
    if not team.exists():
        print(f"  SIGINT run: the launcher ended before the team joined: {proc.stderr.read()}")
        return
    pids = list(json.loads(team.read_text())["pids"].values())
    time.sleep(after_s)
    t = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait()

    def alive(p):
        try:
            return Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return False

    while any(alive(p) for p in pids):
        time.sleep(0.01)
    took = time.monotonic() - t
    sc = json.loads((out / "r" / "score.json").read_text())
    errors = sum("internal error" in p.read_text() for p in (out / "r" / "logs").glob("*.log"))
    print(
        f"  SIGINT to the group: every process gone after {took:.2f} s, rc {proc.returncode}, "
        f"decisions {sc['metrics'].get('decisions')}, comm_bytes {sc['metrics'].get('comm_bytes')}, "
        f"uncollected {sc['transport'].get('uncollected')}, logs with 'internal error': {errors}"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--sigint", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"team{args.n}.yaml"
        path.write_text(yaml.safe_dump(generated_team(args.n, "pointmass", 30.0, None)))
        start = 120.0 + 20.0 * args.n  # start-up is slow on a loaded machine
        print(f"{args.n} point-mass vehicles, {args.duration:.0f} s lockstep, machine as is:")
        team_run(path, args.duration, start)
        print(f"... with a CPU hog on each of {os.cpu_count()} cores:")
        with hog(os.cpu_count() or 2):
            team_run(path, args.duration, start)
        if args.sigint:
            sigint_run(path, 3.0)


if __name__ == "__main__":
    main()
