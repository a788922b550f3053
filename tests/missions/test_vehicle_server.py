"""Vehicles forked from the launcher's fork server (issue 12: start-up and memory per vehicle
process) keep the lifetime of executed ones (issue 13): real processes and Zenoh sessions."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest
import yaml

from refswarm.missions.build import Overrides
from refswarm.missions.launcher import LaunchOptions, run_processes
from refswarm.missions.scoring import score
from refswarm.missions.vehicle_server import SPAWN_ENV, spawn_mode
from tests.missions.test_scale import ideal_team
from tests.missions.zenoh_helpers import alive, cpu_hog, strip, vehicle_processes, wait_until


def _smaps_mb(pid: int) -> dict[str, float]:
    out = {}
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
        name = line.split(":")[0]
        if name in ("Rss", "Pss"):
            out[name] = int(line.split()[1]) / 1024
    return out


def _footprints(logs: Path) -> dict[int, dict]:
    out = {}
    for log in logs.glob("vehicle-*.log"):
        for line in log.read_text().splitlines():
            if ": footprint " in line:
                out[int(log.stem.split("-")[1])] = eval(line.split(": footprint ", 1)[1])  # noqa: S307
    return out


def _run(tmp_path: Path, spawn: str, n: int = 4, duration: float = 1.0, **kw):
    path = tmp_path / f"team-{n}.yaml"
    path.write_text(yaml.safe_dump(ideal_team(n, duration)))
    logs = tmp_path / f"logs-{spawn}"
    mem: dict[int, dict] = {}

    def on_started(team):
        for vid, proc in team.procs.items():
            mem[vid] = _smaps_mb(proc.pid)
        if "on_started" in kw:
            kw["on_started"](team)

    saved = os.environ.get(SPAWN_ENV)
    os.environ[SPAWN_ENV] = spawn
    try:
        res, fig = run_processes(
            path,
            Overrides(),
            LaunchOptions(log_dir=logs),
            on_started=on_started,
            progress=kw.get("progress"),
        )
    finally:
        if saved is None:
            os.environ.pop(SPAWN_ENV, None)
        else:
            os.environ[SPAWN_ENV] = saved
    assert vehicle_processes(fig["run_id"]) == []  # the fork server included
    return res, fig, logs, mem


def test_spawn_mode_is_fork_on_linux_unless_exec_is_asked_for(monkeypatch):
    monkeypatch.delenv(SPAWN_ENV, raising=False)
    assert spawn_mode() == "fork"
    monkeypatch.setenv(SPAWN_ENV, "exec")
    assert spawn_mode() == "exec"
    monkeypatch.setenv(SPAWN_ENV, "bogus")
    assert spawn_mode() == "fork"


def test_forked_vehicles_start_lean_share_their_pages_and_score_as_executed_ones(tmp_path):
    """Four vehicles forked, then four executed: the same score (the fork changes nothing
    of the run), and the forked ones do a fraction of the start-up work (CPU seconds from
    process creation to ``ready``: executed 0.37-0.48 s, forked 0.03 s) with RSS below the
    issue's 60 MB (executed 64.6 MB) and half the proportional set size (PSS 18 vs 34 MB:
    they share the server's pages copy-on-write); no heavy module in either."""
    res_f, fig_f, logs_f, mem_f = _run(tmp_path, "fork")
    res_e, fig_e, logs_e, mem_e = _run(tmp_path, "exec")
    assert fig_f["spawn"] == "fork" and fig_e["spawn"] == "exec"
    assert fig_f["vehicles_crashed"] == [] and fig_e["vehicles_crashed"] == []
    assert strip(score(res_f)[0]) == strip(score(res_e)[0])
    fp_f, fp_e = _footprints(logs_f), _footprints(logs_e)
    assert sorted(fp_f) == sorted(fp_e) == [1, 2, 3, 4]
    team = json.loads((logs_f / "team.json").read_text())
    server = team["fork_server"]
    assert (
        server is not None and json.loads((logs_e / "team.json").read_text())["fork_server"] is None
    )
    for vid in fp_f:
        f, e = fp_f[vid], fp_e[vid]
        assert f["heavy_modules"] == [] and e["heavy_modules"] == []
        assert f["ready_cpu_s"] < 0.25 * e["ready_cpu_s"], (f, e)
        assert f["ready_rss_mb"] < 60.0, f
        assert mem_f[vid]["Pss"] < 0.75 * mem_e[vid]["Pss"], (mem_f, mem_e)
    print(
        "forked vs executed: ready CPU",
        [fp_f[v]["ready_cpu_s"] for v in fp_f],
        [fp_e[v]["ready_cpu_s"] for v in fp_e],
        "PSS MB",
        [round(mem_f[v]["Pss"], 1) for v in mem_f],
        [round(mem_e[v]["Pss"], 1) for v in mem_e],
    )


def test_a_killed_forked_vehicle_is_seen_at_once_with_its_exit_code(tmp_path):
    state: dict = {}

    def progress(k, n, wall, info):
        if k >= 100 and "killed" not in state:
            state["killed"] = time.monotonic()
            os.kill(state["team"].procs[3].pid, signal.SIGKILL)

    _, fig, _, _ = _run(
        tmp_path,
        "fork",
        duration=3.0,
        on_started=lambda team: state.update(team=team),
        progress=progress,
    )
    assert fig["vehicles_crashed"] == [3]
    assert fig["lost_because"]["3"] == "process exited with code -9"


@pytest.mark.parametrize("victim", ["server", "launcher"])
def test_forked_vehicles_die_with_their_fork_server_and_launcher_within_3_s(tmp_path, victim):
    """SIGKILL of the fork server mid-run: its vehicles get SIGTERM (their parent-death
    signal) and leave, the launcher sees every one exit and ends the run; SIGKILL of the
    launcher (a ``refswarm run`` process): the server dies with it (SIGKILL) and the
    vehicles with the server.  Everything is gone within the issue's 3 s (with a CPU hog on
    both cores when the launcher is killed)."""
    import subprocess
    import sys

    from tests.missions.zenoh_helpers import ROOT, launched_vehicles

    if victim == "server":
        state: dict = {}

        def on_started(team):
            state["pids"] = [p.pid for p in team.procs.values()]
            state["server"] = team.server.proc.pid

        def progress(k, n, wall, info):
            if k >= 100 and "killed" not in state:
                state["killed"] = time.monotonic()
                os.kill(state["server"], signal.SIGKILL)

        _, fig, _, _ = _run(
            tmp_path, "fork", duration=20.0, on_started=on_started, progress=progress
        )
        took = time.monotonic() - state["killed"]
        assert fig["vehicles_crashed"] == [1, 2, 3, 4]
        assert not any(alive(p) for p in state["pids"])
        assert took < 3.0, took
        return
    path = tmp_path / "team.yaml"
    path.write_text(yaml.safe_dump(ideal_team(4, 60.0)))
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    env[SPAWN_ENV] = "fork"
    launcher = subprocess.Popen(
        [sys.executable, "-m", "refswarm", "run", str(path), "--quiet", "--realtime"]
        + ["--out", str(out)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    team: dict = {}
    try:
        assert wait_until((out / "logs" / "team.json").exists, 120)
        team.update(json.loads((out / "logs" / "team.json").read_text()))
        pids = [*team["pids"].values(), team["fork_server"]]
        assert sorted(launched_vehicles(launcher.pid)) == sorted(team["pids"].values())
        with cpu_hog():
            os.kill(launcher.pid, signal.SIGKILL)
            t = time.monotonic()
            launcher.wait(5)
            wait_until(lambda: not any(alive(p) for p in pids), 20)
            took = time.monotonic() - t
        print(f"launcher SIGKILLed: server and vehicles gone in {took:.2f} s (CPU hog)")
        assert not any(alive(p) for p in pids) and took < 3.0, took
    finally:
        if launcher.poll() is None:
            os.killpg(launcher.pid, signal.SIGKILL)
            launcher.wait(5)
        for pid in vehicle_processes(team["run_id"]) if team else ():
            os.kill(pid, signal.SIGKILL)


def test_the_server_reports_every_exit_even_of_children_that_exit_at_once(tmp_path):
    """Twenty vehicles without their arguments exit within milliseconds of their fork: each exit
    code (2, a one-line error in its log) reaches its handle.  The server is single-threaded
    before each fork, shrugs off SIGINT/SIGTERM (a Ctrl-C of the process group must not take
    the vehicles' parent away) and leaves when its pipe closes."""
    from refswarm.missions.vehicle_server import VehicleServer

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    server = VehicleServer(sys.executable, env, "exits", tmp_path / "server.log")
    try:
        assert server.threads == 1
        for sig in (signal.SIGINT, signal.SIGTERM):
            os.kill(server.proc.pid, sig)
        kids = [server.spawn(["vehicle", "m.yaml"], tmp_path / f"v{i}.log") for i in range(20)]
        assert [v.wait(30) for v in kids] == [2] * 20
        assert "arguments are required: --id" in (tmp_path / "v7.log").read_text()
        assert server.proc.poll() is None
    finally:
        server.close()
    assert server.proc.returncode == 0
