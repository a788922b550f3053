"""`refswarm sweep`: a real local process pool, Ctrl-C and --resume, a real Dask cluster."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from refswarm.missions.run_once import Impairments, run_once
from refswarm.missions.rundir import LIBRARY
from refswarm.missions.sweep import (
    STATUSES,
    SweepSpec,
    execute,
    make_plan,
    metric_columns,
    read_runs,
)
from refswarm.missions.sweep_report import wilson

ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1")


def _sweep(missions, out: Path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "refswarm", "sweep", *missions, "--seeds", "1-3"]
    cmd += ["--loss", "0,0.3", "--duration", "2", "--out", str(out), "--quiet", *extra]
    return subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _complete_rows(path: Path) -> list[list[str]]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    assert all(len(r) == len(header) for r in body), "runs.csv has a partial row"
    assert all(r[header.index("status")] in STATUSES for r in body)
    return body


@pytest.fixture(scope="module")
def missions(tmp_path_factory) -> list[str]:
    """A formation mission whose criteria hold in 2 s, and target-detection (fails in 2 s)."""
    d = tmp_path_factory.mktemp("missions")
    data = yaml.safe_load((LIBRARY / "formation-delay.yaml").read_text())
    data["name"] = "formation-short"
    data["criteria"] = {"min_separation_m": ">= 0.5", "collisions": "== 0"}
    (d / "formation-short.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return [str(d / "formation-short.yaml"), "target-detection"]


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory, missions):
    """A 2 x 3 x 2 sweep on a local pool, interrupted by SIGINT, resumed on 2 workers."""
    out = tmp_path_factory.mktemp("sweep") / "local"
    proc = _sweep(missions, out, "--workers", "1", "--keep", "all")
    csv_path = out / "runs.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if csv_path.exists() and len(csv_path.read_text().splitlines()) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    before = _complete_rows(csv_path)
    first = {r[1]: (out / "runs" / r[1] / "score.json").stat().st_mtime_ns for r in before}
    resumed = _sweep(missions, out, "--workers", "2", "--keep", "all", "--resume")
    stdout, stderr = resumed.communicate(timeout=300)
    return out, proc.returncode, err, before, first, resumed.returncode, stdout + stderr


def test_interrupt_leaves_complete_rows_and_resume_skips_them(local_sweep):
    out, code, err, before, first, code2, log = local_sweep
    assert code == 130, err
    assert 2 <= len(before) < 12
    rows = _complete_rows(out / "runs.csv")
    assert [int(r[0]) for r in rows] == list(range(12))
    assert f"resumed: {len(before)} runs already finished, {12 - len(before)} run now" in log
    for key, mtime in first.items():  # the finished runs were not run again
        assert (out / "runs" / key / "score.json").stat().st_mtime_ns == mtime
    assert {tuple(r) for r in before} <= {tuple(r) for r in rows}
    assert code2 == 1  # target-detection fails its criteria in 2 s


def test_rows_equal_single_runs_and_junit_counts_failures(local_sweep, missions, tmp_path):
    out = local_sweep[0]
    rows = read_runs(out / "runs.csv")
    assert len(rows) == 12
    for r in rows:
        path = (
            missions[0] if r["mission"] == "formation-short" else LIBRARY / f"{r['mission']}.yaml"
        )
        imp = Impairments(seed=int(r["seed"]), loss=float(r["loss"]), duration_s=2.0)
        sc = run_once(path, tmp_path / r["key"], imp)
        for k in metric_columns():
            v = sc["metrics"].get(k)
            want = "" if v is None else ("true" if v is True else "false" if v is False else str(v))
            assert r[f"m:{k}"] == (repr(v) if isinstance(v, float) else want), (r["key"], k)
        assert r["status"] == ("passed" if sc["passed"] else "failed")
    statuses = [r["status"] for r in rows]
    assert statuses.count("passed") == 6 and statuses.count("failed") == 6
    suite = ET.parse(out / "junit.xml").getroot().find("testsuite")
    assert suite.get("tests") == "12" and suite.get("failures") == "6"
    assert len(suite.findall("testcase")) == 12
    failures = [c for c in suite.findall("testcase") if c.find("failure") is not None]
    assert {c.get("classname") for c in failures} == {"sweep.target-detection"}
    summary = (out / "summary.md").read_text()
    lo, hi = wilson(3, 3)
    assert f"| formation-short | 0.0 | 3 | 3 | 100% | {lo:.0%}-{hi:.0%} |" in summary
    assert (out / "heatmap.png").stat().st_size > 1000
    assert (out / "metrics.png").stat().st_size > 1000


def test_crashed_run_is_an_error_row(tmp_path):
    text = (
        (LIBRARY / "formation-delay.yaml")
        .read_text()
        .replace("trajectory: path}", "trajectory: nowhere}")
    )
    task = {
        "key": "k", "index": 0, "mission": "x", "params": {"seed": 1, "duration_s": 1.0},
        "text": text, "filename": "broken.yaml", "transport": "inproc", "keep": "failed",
        "run_dir": str(tmp_path / "run"),
    }  # fmt: skip
    row = execute(task)["row"]
    assert row["status"] == "error" and row["exit_code"] == "3"
    assert "nowhere" in row["error"] and "broken.yaml" in row["error"]
    assert (tmp_path / "run").exists()  # --keep failed keeps what the crashed run wrote


def test_set_and_burst_loss_edit_the_mission():
    plan = make_plan(
        SweepSpec(
            missions=("formation-delay",),
            burst_loss=(0.2,),
            sets=(("reference.beta", (0.3, 0.5)),),
            burst_length=5.0,
        )
    )
    assert len(plan.runs) == 2 and len({r.key for r in plan.runs}) == 2
    for run, beta in zip(plan.runs, (0.3, 0.5), strict=True):
        data = yaml.safe_load(run.text)
        assert data["reference"]["beta"] == beta
        loss = data["link"]["loss"]
        assert loss["model"] == "gilbert" and loss["p_bg"] == pytest.approx(0.2)
        pi_bad = loss["p_gb"] / (loss["p_gb"] + loss["p_bg"])
        assert pi_bad == pytest.approx(0.2)  # the stationary loss rate
    with pytest.raises(ValueError, match="reference.zzz"):
        make_plan(SweepSpec(missions=("formation-delay",), sets=(("reference.zzz", (1,)),)))


def test_wilson_interval_matches_the_closed_form():
    assert wilson(0, 10) == pytest.approx((0.0, 0.27753), abs=1e-5)
    assert wilson(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-5)


@pytest.fixture()
def dask_cluster(tmp_path):
    """A real `dask scheduler` and two `dask worker` processes on 127.0.0.1."""
    sched_file = tmp_path / "scheduler.json"
    common = ["--no-dashboard"]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
             "--port", "0", "--scheduler-file", str(sched_file), *common],
            env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        import json

        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "distributed.cli.dask_worker", address,
                     "--nthreads", "1", "--host", "127.0.0.1", *common],
                    env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                )
            )  # fmt: skip
        from distributed import Client

        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=90)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_dask_cluster_gives_the_same_runs_csv(local_sweep, missions, dask_cluster, tmp_path):
    out = tmp_path / "dask"
    proc = _sweep(missions, out, "--scheduler", dask_cluster, "--keep", "failed")
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 1, stderr
    local = local_sweep[0]
    assert (out / "runs.csv").read_bytes() == (local / "runs.csv").read_bytes()
    kept = sorted(p.name for p in (out / "runs").iterdir())
    failed = sorted(r["key"] for r in read_runs(out / "runs.csv") if r["status"] == "failed")
    assert kept == failed  # shipped back from the workers: no shared file system needed
    for key in failed:
        a, b = (_no_wall_clock(d / "runs" / key / "score.json") for d in (out, local))
        assert a == b


def _no_wall_clock(path: Path) -> dict:
    import json

    sc = json.loads(path.read_text())
    for k in ("wall_s", "realtime_factor"):
        sc["metrics"].pop(k)
    return sc


def test_random_sample_draws_distinct_grid_points_reproducibly():
    spec = dict(missions=("formation-delay",), seed=(1, 2, 3), loss=(0.0, 0.2, 0.4))
    full = {r.key for r in make_plan(SweepSpec(**spec)).runs}
    a = make_plan(SweepSpec(**spec, sample=4, sample_seed=7)).runs
    b = make_plan(SweepSpec(**spec, sample=4, sample_seed=7)).runs
    c = make_plan(SweepSpec(**spec, sample=4, sample_seed=8)).runs
    assert len(full) == 9 and len({r.key for r in a}) == 4
    assert {r.key for r in a} <= full
    assert [r.key for r in a] == [r.key for r in b] != [r.key for r in c]
