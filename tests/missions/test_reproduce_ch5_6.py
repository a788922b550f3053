"""``refswarm reproduce ch5-internal-dynamics`` end to end (the Chapter 6 runs are exercised
through their setups in tests/agents/control/test_marine_laws.py; the full reproductions take
10-40 s each)."""

import csv
import json

from refswarm.missions.reproduce.registry import examples, reproduce

NAMES = (
    "ch5-internal-dynamics",
    "ch6-direct-circle",
    "ch6-direct-octomorphic",
    "ch6-dsc-circle",
    "ch6-indirect-circle",
    "ch6-indirect-octomorphic",
)


def test_marine_names_are_registered():
    table = examples()
    for n in NAMES:
        assert n in table


def test_internal_dynamics_writes_a_s_for_both_lengths(tmp_path):
    m = reproduce("ch5-internal-dynamics", tmp_path)
    for f in ("figure.png", "trajectory.csv", "metrics.json"):
        assert (tmp_path / f).stat().st_size > 100
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert abs(saved["a_s_l1"] - 0.19640) < 5e-5 and abs(saved["a_s_l05"] - 0.24040) < 5e-5
    assert m["passed"] and all(saved["criteria"].values())
    assert 0.244 <= saved["a_c_l1"] <= 0.246 and 0.285 <= saved["a_c_l05"] <= 0.288
    with open(tmp_path / "trajectory.csv") as fh:
        header = next(csv.reader(fh))
    assert "a_l1" in header and "re_lambda1_printed_l05" in header
