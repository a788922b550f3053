"""The pytest plugin: a folder of mission files becomes a test suite (also with -n 2)."""

from __future__ import annotations

import re

import yaml

from refswarm.missions.pytest_plugin import parse_seeds, split_seeds
from refswarm.missions.rundir import LIBRARY

pytest_plugins = ["pytester"]


def _mission(name: str, criteria: dict, seeds=None) -> str:
    data = yaml.safe_load((LIBRARY / "formation-delay.yaml").read_text())
    data.update(name=name, duration_s=2.0, criteria=criteria)
    text = yaml.safe_dump(data, sort_keys=False)
    if seeds is not None:
        text = f"seeds: {seeds}\n" + text
    return text


def _folder(pytester, seeds=None):
    d = pytester.mkdir("my_missions")
    (d / "good.yaml").write_text(
        _mission("good", {"min_separation_m": ">= 0.5", "collisions": "== 0"}, seeds)
    )
    (d / "bad.yaml").write_text(
        _mission("bad", {"collisions": "== 0", "final_min_separation_m": "1.8..2.2"}, seeds)
    )
    return d


def test_one_passing_one_failing_mission(pytester):
    d = _folder(pytester)
    res = pytester.runpytest_subprocess("--missions", str(d), "-p", "no:cacheprovider")
    res.assert_outcomes(passed=1, failed=1)
    assert res.ret == 1
    out = res.stdout.str()
    assert "FAILED my_missions/bad.yaml::bad" in out
    assert re.search(r"final_min_separation_m = 0\.\d+  \(limit 1\.8\.\.2\.2\)", out)
    assert "collisions =" not in out  # only the failing criteria are listed
    assert f"run directory: {pytester.path}/runs/pytest/bad-file-seed" in out
    assert (pytester.path / "runs" / "pytest" / "good-file-seed" / "score.json").exists()


def test_seeds_make_one_item_each_and_run_on_two_workers(pytester):
    d = _folder(pytester, seeds="[1, 2]")
    res = pytester.runpytest_subprocess("--missions", str(d), "-n", "2", "-p", "no:cacheprovider")
    res.assert_outcomes(passed=2, failed=2)
    out = res.stdout.str()
    assert "bad.yaml::bad[seed=1]" in out and "bad.yaml::bad[seed=2]" in out
    assert "created: 2/2 workers" in out
    for s in (1, 2):
        assert (pytester.path / "runs" / "pytest" / f"good-s{s}" / "score.json").exists()


def test_mission_seeds_option_and_bad_file_line(pytester):
    d = pytester.mkdir("m")
    (d / "x.mission.yaml").write_text(
        _mission("x", {"collisions": "== 0"}).replace("duration_s: 2.0", "duration_s: -1")
    )
    # in-process: the file fails validation before anything runs
    res = pytester.runpytest(str(d), "--mission-seeds", "3-4", "-p", "no:cacheprovider")
    res.assert_outcomes(failed=2)
    assert "x.mission.yaml::x[seed=3]" in res.stdout.str()
    assert "x.mission.yaml::x[seed=4]" in res.stdout.str()
    line = 1 + _mission("x", {}).splitlines().index("duration_s: 2.0")
    assert f"bad mission file: {d}/x.mission.yaml:{line}: field duration_s" in res.stdout.str()


def test_seeds_key_is_stripped_keeping_line_numbers():
    text = "name: a\nseeds:\n  - 1\n  - 5\nduration_s: 3\n"
    stripped, raw, line = split_seeds(text)
    assert raw == [1, 5] and line == 2
    assert stripped.splitlines()[4] == "duration_s: 3"
    assert yaml.safe_load(stripped) == {"name": "a", "duration_s": 3}
    assert parse_seeds("1-3,7", "x") == [1, 2, 3, 7]
