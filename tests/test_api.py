"""The public API (``import refswarm``): the same results as the command line, one error type."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import refswarm
from refswarm.missions.cli import main
from refswarm.missions.rundir import LIBRARY
from refswarm.missions.scoring import WALL_CLOCK_KEYS

# formation-delay, shortened past its t = 15 s decision so that a delayed decision is replayed
DURATION = 22.0


def _comparable(sc: dict) -> dict:
    sc = json.loads(json.dumps(sc))  # the JSON form score.json has
    sc.pop("transport", None)  # delivery latencies over Zenoh are wall-clock figures
    for key in WALL_CLOCK_KEYS:
        sc["metrics"].pop(key, None)
    return sc


@pytest.mark.parametrize("transport", ["inproc", "zenoh"])
def test_api_score_equals_the_cli_score_json(tmp_path, transport):
    args = ["run", "formation-delay", "--quiet", "--seed", "3", "--duration", str(DURATION)]
    args += ["--transport", transport, "--out", str(tmp_path / "cli")]
    assert main(args) in (0, 1)
    cli = json.loads((tmp_path / "cli" / "score.json").read_text())
    res = refswarm.run_mission("formation-delay", seed=3, duration=DURATION, transport=transport)
    assert res.out is None and not (tmp_path / "api").exists()
    assert _comparable(res.score) == _comparable(cli)
    assert res.metrics["decisions"] == 1  # the spacing order at 15 s was made and delivered
    assert res.passed == cli["passed"]


def test_run_result_telemetry_figure_and_save(tmp_path):
    res = refswarm.run_mission(LIBRARY / "formation-delay.yaml", duration=DURATION, loss=0.2)
    tel = res.telemetry
    n = res.metrics["vehicles"]
    rows = len(tel["t"])
    assert rows % n == 0 and rows // n == int(DURATION / 0.1) + 1  # a sample every 10 ticks
    for key in ("position", "velocity", "reference", "desired", "control"):
        assert tel[key].shape == (rows, 2)
    one = res.vehicle(2)
    assert np.all(np.diff(one["t"]) > 0) and set(one["vehicle"]) == {2}
    # ideal vehicles track their own reference exactly; the desired point is metres away
    assert np.max(np.abs(one["position"] - one["reference"])) < 1e-9
    assert np.max(np.linalg.norm(one["position"] - one["desired"], axis=1)) > 0.5
    fig = res.figure()
    assert len(fig.axes) >= 2  # panels split at the decision stamp
    out = res.save(tmp_path / "run")
    assert json.loads((out / "score.json").read_text())["metrics"] == json.loads(
        json.dumps(res.metrics)
    )
    csv = np.loadtxt(out / "telemetry.csv", delimiter=",", skiprows=1)
    assert csv.shape[0] == rows
    np.testing.assert_allclose(csv[:, 2:4], tel["position"], atol=5e-7)
    assert res.decisions and "applied" in res.decisions[0]


def test_a_mapping_is_a_mission_and_progress_reports(tmp_path):
    import yaml

    data = yaml.safe_load((LIBRARY / "formation-delay.yaml").read_text())
    data["duration_s"] = 2.0
    seen: list[dict] = []
    res = refswarm.run_mission(data, progress=seen.append)
    assert res.metrics["duration_s"] == pytest.approx(2.0)
    assert seen and seen[-1]["fraction"] == pytest.approx(1.0)
    assert {"t", "duration", "wall", "fraction", "messages"} <= set(seen[-1])


def test_bad_mission_raises_mission_error_naming_file_line_and_field(tmp_path):
    text = (LIBRARY / "formation-delay.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("duration_s: 40", "duration_s: -4"))
    line = 1 + text.splitlines().index("duration_s: 40")
    with pytest.raises(refswarm.MissionError) as err:
        refswarm.load_mission(bad)
    assert str(err.value).startswith(f"{bad}:{line}: field duration_s:")
    with pytest.raises(refswarm.MissionError, match="bad.yaml:"):
        refswarm.run_mission(bad)
    # the command line prints the same text
    assert main(["check", str(bad)]) == 2
    with pytest.raises(refswarm.MissionError, match=r"<dict>:\d+: field team"):
        refswarm.load_mission({"name": "x", "duration_s": 3, "tasks": [], "team": {"kind": 3}})


def test_bad_overrides_and_unknown_names_are_value_errors():
    with pytest.raises(ValueError, match="delay"):
        refswarm.run_mission("formation-delay", delay=-1)
    with pytest.raises(ValueError, match="transport"):
        refswarm.run_mission("formation-delay", transport="carrier-pigeon")
    with pytest.raises(ValueError, match="did you mean ch2-lienard-tracking"):
        refswarm.reproduce("ch2-lienard-trackin")
    names = refswarm.list_reproductions()
    assert "ch2-lienard-tracking" in names and "ch3-quadrotor" in names
    assert "target-detection" in refswarm.list_missions()


def test_reproduce_returns_metrics_and_writes_where_asked(tmp_path):
    metrics = refswarm.reproduce("ch5-internal-dynamics", out=tmp_path)
    assert (tmp_path / "figure.png").stat().st_size > 1000
    assert json.loads((tmp_path / "metrics.json").read_text()).keys() == metrics.keys()


@pytest.mark.parametrize("where", ["checkout", "elsewhere"])
def test_import_agents_fails(tmp_path, where):
    """Only ``refswarm`` is importable: not the folders, not even from the checkout's root."""
    import subprocess
    import sys

    cwd = Path(__file__).resolve().parents[1] if where == "checkout" else tmp_path
    for name in ("agents", "comms", "dynamics", "missions"):
        proc = subprocess.run(
            [sys.executable, "-c", f"import {name}"], cwd=cwd, capture_output=True, text=True
        )
        assert proc.returncode == 1, proc.stderr
        assert "ModuleNotFoundError" in proc.stderr or f"import refswarm.{name}" in proc.stderr
