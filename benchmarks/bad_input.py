"""Bad mission files: time and peak memory of the hardened loader, and the team-size estimate.

Prints, for pathological inputs (alias bomb, deep nesting, 20 000-item lists, a file over the
size limit, bad encodings), the time and tracemalloc peak until the one-line MissionError; the
parse time of every bundled mission with the loader of ``--baseline REV`` (default: the commit
before issue 17) and with the current one, in one run; and, with ``--scale``, the wall-clock
seconds per simulated second of ideal-vehicle teams next to
:func:`refswarm.missions.build.compute_estimate_s` (the estimate behind ``refswarm check``'s
real-time warning).

    OPENBLAS_NUM_THREADS=1 nice -n 10 .venv/bin/python benchmarks/bad_input.py [--scale]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
import tracemalloc
import types
from pathlib import Path

from refswarm.missions.loader import MAX_BYTES, MissionError, load, parse
from refswarm.missions.rundir import LIBRARY, bundled

ROOT = Path(__file__).resolve().parents[1]
BASE = (LIBRARY / "target-detection.yaml").read_text()


def cases() -> dict[str, bytes]:
    bomb = 'a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + "".join(
        f"a{j}: &a{j} [" + ",".join([f"*a{j - 1}"] * 9) + "]\n" for j in range(1, 10)
    )
    return {
        "alias bomb (9^9)": (bomb + BASE).encode(),
        "10 000-deep flow list": ("name: " + "[" * 10_000 + "]" * 10_000 + "\n" + BASE).encode(),
        "10 000-deep map in criteria": (
            BASE + "criteria2: " + "{a: " * 10_000 + "1" + "}" * 10_000 + "\n"
        ).encode(),
        "20 000 obstacles": BASE.replace(
            "obstacles: [", "obstacles: [" + "[1,1]," * 20_000
        ).encode(),
        "most values (25 x 1999 waypoints)": (
            BASE
            + "trajectories2:\n"
            + "".join(
                f"  w{j}: {{type: waypoints, speed: 1, points: [{'[0, 0],' * 1999}]}}\n"
                for j in range(25)
            )
        ).encode(),
        "file over the limit (2 MiB)": (BASE + "#" * (2 * MAX_BYTES) + "\n").encode(),
        "UTF-16 with BOM": b"\xff\xfe" + BASE.encode("utf-16-le"),
        "binary": bytes(range(256)) * 64,
    }


def measure(raw: bytes) -> tuple[float, float, str]:
    """(seconds, peak bytes, answer): the time without tracemalloc, the peak with it."""
    with tempfile.NamedTemporaryFile(suffix=".yaml", delete=False) as fh:
        fh.write(raw)
    walls = []
    for traced in (False, True):
        if traced:
            tracemalloc.start()
        t0 = time.perf_counter()
        try:
            load(fh.name)
            msg = "accepted"
        except MissionError as exc:
            msg = str(exc).split(": ", 1)[1][:70]
        walls.append(time.perf_counter() - t0)
        if traced:
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
    Path(fh.name).unlink()
    return walls[0], peak, msg


def old_loader(rev: str):
    src = subprocess.run(
        ["git", "show", f"{rev}:missions/loader.py"], cwd=ROOT, capture_output=True, text=True
    )
    if src.returncode != 0:
        return None
    mod = types.ModuleType("old_loader")
    exec(compile(src.stdout, "old_loader", "exec"), mod.__dict__)  # noqa: S102 - our own history
    return mod


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", default="cd2e980")
    ap.add_argument("--scale", action="store_true")
    args = ap.parse_args()
    print(f"{'input':32s} {'time':>9s} {'peak':>9s}  answer")
    for name, raw in cases().items():
        wall, peak, msg = measure(raw)
        print(f"{name:32s} {wall * 1e3:7.1f} ms {peak / 1e6:6.1f} MB  {msg}")
    old = old_loader(args.baseline)
    texts = [p.read_text() for p in bundled()]
    reps = 20
    t0 = time.perf_counter()
    for _ in range(reps):
        for t in texts:
            parse(t, "m.yaml")
    new_s = (time.perf_counter() - t0) / reps
    line = f"bundled missions ({len(texts)}): parse {new_s * 1e3:.1f} ms (current)"
    if old is not None:
        t0 = time.perf_counter()
        for _ in range(reps):
            for t in texts:
                old.parse(t, "m.yaml")
        old_s = (time.perf_counter() - t0) / reps
        line += f", {old_s * 1e3:.1f} ms ({args.baseline}); ratio old/new {old_s / new_s:.2f}"
    print(line)
    if args.scale:
        from refswarm.missions.build import build, compute_estimate_s
        from refswarm.missions.runner import run

        for n in (4, 16, 64):
            veh = "\n".join(
                f"    - {{id: {i + 1}, position: [{2 * (i % 16)}, {2 * (i // 16)}]}}"
                for i in range(n)
            )
            text = (
                f"name: s\nduration_s: 1\nteam:\n  vehicles:\n{veh}\ntrajectories:\n"
                "  p: {type: line, origin: [0, 0], velocity: [1, 0]}\n"
                "tasks:\n  - {number: 1, name: go, actions: [{vehicles: all, trajectory: p}]}\n"
            )
            m, lines = parse(text, "s.yaml")
            scn = build(m, lines, "s.yaml")
            t0 = time.perf_counter()
            run(scn)
            wall = time.perf_counter() - t0
            est = compute_estimate_s(n, 0.01)
            print(f"team of {n:3d}: {wall:6.2f} s per simulated s; estimate {est:6.2f} s")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
