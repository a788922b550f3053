"""Pass rates of the bundled missions over seeds and link impairments (issue 14).

Every run is lockstep and in process (same score as over Zenoh), so the table is reproducible:

    nice -n 10 .venv/bin/python benchmarks/seed_robustness.py                     # everything
    nice -n 10 .venv/bin/python benchmarks/seed_robustness.py --missions target-detection \\
        --seeds 1-40 --impairments none,loss20-1s --jobs 2

Impairments: ``none`` (the mission's own link), ``loss20-1s`` (20 % Bernoulli, 1 s delay),
``loss50-1s``, ``loss40-2s``, ``loss50-2s``, ``loss50-5s``, ``ge-1s`` (Gilbert-Elliott in time: ge:0.05,0.9,2s,10s, 1 s).
For each (mission, impairment) it prints the pass rate, the runs with a collision, the runs
with a decision applied late (by replay), the lowest and mean bandwidth saving (baseline
broadcast bytes / bytes sent) and the criteria that failed most often.  A run that
stops on a vehicle failure (``VehicleFailure``: a singular controller, a diverging plant) is a
failed run, its reason in that column.
"""

from __future__ import annotations

import argparse
import os
import sys
import typing
from collections import Counter
from multiprocessing import Pool
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "missions" / "library"

IMPAIRMENTS = {
    "none": {},
    "loss20-1s": {"delay_s": 1.0, "loss": "0.2"},
    "loss50-1s": {"delay_s": 1.0, "loss": "0.5"},
    "loss40-2s": {"delay_s": 2.0, "loss": "0.4"},
    "loss50-2s": {"delay_s": 2.0, "loss": "0.5"},
    "ge-1s": {"delay_s": 1.0, "loss": "ge:0.05,0.9,2s,10s"},
    "loss50-5s": {"delay_s": 5.0, "loss": "0.5"},
}


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def one(job: tuple[str, str, int, float | None, str | None]) -> tuple[str, str, int, dict]:
    name, imp, seed, duration, per = job
    from refswarm.missions.build import Overrides, VehicleFailure, build
    from refswarm.missions.loader import load
    from refswarm.missions.runner import run
    from refswarm.missions.scoring import score

    mission, lines, source = load(LIB / f"{name}.yaml")
    if per is not None:
        dm = mission.decision_making.model_copy(update={"lead_miss_per": per})
        mission = mission.model_copy(update={"decision_making": dm})
    ov = Overrides(seed=seed, duration_s=duration, **IMPAIRMENTS[imp])
    try:
        sc, _ = score(run(build(mission, lines, source, ov)))
    except VehicleFailure as exc:  # the run ends there: a failed run, reason in the table
        return (
            name,
            imp,
            seed,
            {
                "passed": False,
                "failed": [f"vehicle failure ({exc.reason.split(':')[0]})"],
                "collision": False,
                "late": False,
                "saving": None,
            },
        )
    m = sc["metrics"]
    return (
        name,
        imp,
        seed,
        {
            "passed": sc["passed"],
            "failed": [k for k, c in sc["criteria"].items() if not c["passed"]],
            "collision": m["collisions"] > 0,
            "late": m["decisions_applied_by_replay"] > 0,
            "saving": m["bandwidth_saving"],
        },
    )


def main(argv: list[str] | None = None) -> int:
    from refswarm.missions.schema import DecisionSpec

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missions", default=",".join(sorted(p.stem for p in LIB.glob("*.yaml"))))
    ap.add_argument("--seeds", default="1-40")
    ap.add_argument("--impairments", default=",".join(IMPAIRMENTS))
    ap.add_argument("--duration", type=float, default=None, help="shorten every run (s)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument(
        "--lead-miss-per",
        choices=typing.get_args(DecisionSpec.model_fields["lead_miss_per"].annotation),
        default=None,
        help="override decision_making.lead_miss_per (docs/reliable-delivery.md)",
    )
    args = ap.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    missions = args.missions.split(",")
    imps = args.impairments.split(",")
    for imp in imps:
        if imp not in IMPAIRMENTS:
            print(f"unknown impairment {imp!r}; known: {', '.join(IMPAIRMENTS)}", file=sys.stderr)
            return 2
    seeds = _seeds(args.seeds)
    jobs = [
        (m, i, s, args.duration, args.lead_miss_per) for m in missions for i in imps for s in seeds
    ]
    results: dict[tuple[str, str], list[dict]] = {}
    with Pool(args.jobs) as pool:
        for name, imp, seed, r in pool.imap(one, jobs):
            results.setdefault((name, imp), []).append(r)
            mark = "ok" if r["passed"] else "FAIL " + ",".join(r["failed"])
            print(f"  {name:34s} {imp:10s} seed {seed:3d}  {mark}", flush=True)
    print()
    print(
        f"{'mission':34s} {'impairment':10s} {'pass':>9s} {'collide':>8s} {'late':>5s} "
        f"{'saving min':>10s} {'mean':>6s}  failing"
    )
    for (name, imp), rs in results.items():
        n = len(rs)
        ok = sum(r["passed"] for r in rs)
        top = Counter(c for r in rs for c in r["failed"]).most_common(3)
        saved = [r["saving"] for r in rs if r["saving"] is not None]
        low, mean = (min(saved), sum(saved) / len(saved)) if saved else (float("nan"),) * 2
        print(
            f"{name:34s} {imp:10s} {ok:3d}/{n:<3d}{100 * ok / n:3.0f}% "
            f"{sum(r['collision'] for r in rs):8d} {sum(r['late'] for r in rs):5d} "
            f"{low:9.1f}x {mean:5.1f}x  " + ", ".join(f"{c} x{k}" for c, k in top)
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
