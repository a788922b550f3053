"""What the team does when one vehicle's link goes down for a while (issue 14, item 5).

Lockstep, in process (same score as over Zenoh). For each mission, decision mode and outage
(vehicle, from, to) it prints contacts below the safety distance, the minimum separation and
when, the largest reference speed, whether the replicas ended bit-identical and how many
vehicles were declared back; ``--back`` chooses the ``vehicle_back`` rule (``bundled``: the
mission's own, ``none``: removed, so a vehicle lost stays lost, or a lead in seconds):

    nice -n 10 .venv/bin/python benchmarks/outages.py                     # the table of
    nice -n 10 .venv/bin/python benchmarks/outages.py --back none         # docs/reliable-delivery.md
    nice -n 10 .venv/bin/python benchmarks/outages.py --back auto
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "missions" / "library"
OUTAGES = ((4, 5.0, 15.0), (3, 20.0, 30.0), (2, 12.0, 22.0), (2, 6.0, 10.0), (2, 40.0, 40.5))


def one(mission: str, mode: str, outage: tuple, back: str, duration: float) -> dict:
    from refswarm.missions.build import build
    from refswarm.missions.loader import load
    from refswarm.missions.runner import run
    from refswarm.missions.schema import OutageSpec
    from refswarm.missions.scoring import score

    m, lines, source = load(LIB / f"{mission}.yaml")
    rules = []
    for r in m.rules:
        if r.on == "vehicle_back" and back == "none":
            continue
        if r.on == "vehicle_back" and back != "bundled":
            r = r.model_copy(update={"lead_s": back if back == "auto" else float(back)})
        rules.append(r)
    vid, t0, t1 = outage
    link = m.link.model_copy(update={"outages": [OutageSpec(vehicle=vid, from_s=t0, to_s=t1)]})
    dm = m.decision_making.model_copy(update={"mode": mode})
    update = {"duration_s": duration, "rules": rules, "link": link, "decision_making": dm}
    sc, _ = score(run(build(m.model_copy(update=update), lines, source)))
    return sc["metrics"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missions", default="target-detection,formation-delay")
    ap.add_argument("--modes", default="centralized,decentralized")
    ap.add_argument("--back", default="bundled", help="bundled | none | auto | a lead in s")
    ap.add_argument("--duration", type=float, default=45.0)
    args = ap.parse_args(argv)
    print(f"back rule: {args.back}; duration {args.duration} s; mission's own link")
    print(
        "mission            mode           outage        contacts  min sep (t)      "
        "ref speed  identical  back"
    )
    for mission in args.missions.split(","):
        for mode in args.modes.split(","):
            for outage in OUTAGES:
                m = one(mission, mode, outage, args.back, args.duration)
                vid, t0, t1 = outage
                print(
                    f"{mission:18s} {mode:14s} v{vid} {t0:4.1f}-{t1:<5.1f} "
                    f"{m['collisions']:8d}  {m['min_separation_m']:.2f} m ({m['min_separation_t_s']:5.2f} s)"
                    f"  {m['max_reference_speed_mps']:6.2f}  {str(m['replicas_bit_identical']):9s}"
                    f"  {m['vehicles_back']}",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
