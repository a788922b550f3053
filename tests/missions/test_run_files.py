"""The run directory is written whole: an error or a Ctrl-C while it is written never leaves
a truncated ``score.json`` (a terminal's second Ctrl-C once left an empty one)."""

import json
import os
import signal

import pytest

from refswarm.missions import rundir
from refswarm.missions.build import Overrides
from refswarm.missions.lifetime import signals_deferred
from refswarm.missions.loader import load
from refswarm.missions.reproduce import output
from refswarm.missions.reproduce.output import write_metrics


def test_a_failed_write_leaves_the_previous_file_and_no_partial_one(tmp_path):
    path = tmp_path / "score.json"
    write_metrics(path, {"passed": True, "score": 1.0})
    with pytest.raises(TypeError):
        write_metrics(path, {"passed": False, "bad": object()})
    assert json.loads(path.read_text()) == {"passed": True, "score": 1.0}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["score.json"]


def test_a_ctrl_c_while_the_run_directory_is_written_waits_for_whole_files(tmp_path, monkeypatch):
    mission = load(rundir.resolve("target-detection"))[0]
    ov = Overrides(duration_s=0.5)
    sc, log, result = rundir.simulate(mission, ov)
    clean = output._clean
    sent = []

    def interrupted_clean(value):  # a Ctrl-C arrives as score.json is being written
        if not sent:
            sent.append(1)
            os.kill(os.getpid(), signal.SIGINT)
        return clean(value)

    monkeypatch.setattr(output, "_clean", interrupted_clean)
    text = rundir.origin_of(mission).text
    with pytest.raises(KeyboardInterrupt):  # the Ctrl-C still ends the program, afterwards
        rundir.save_run(tmp_path, sc, log, text, ov, result, plot=False)
    assert sent
    assert json.loads((tmp_path / "score.json").read_text())["mission"] == "target-detection"
    rows = (tmp_path / "telemetry.csv").read_text().splitlines()
    assert len(rows) == 1 + len(result.recorder.ticks) * len(result.scenario.plan.index)
    assert not list(tmp_path.glob(".*.part"))


def test_a_deferred_sigterm_with_a_handler_reaches_the_handler_after_the_block():
    got = []
    old = signal.signal(signal.SIGTERM, lambda s, f: got.append(s))
    try:
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGTERM)
            assert got == []
        assert got == [signal.SIGTERM]  # once: a second signal changes nothing
    finally:
        signal.signal(signal.SIGTERM, old)
