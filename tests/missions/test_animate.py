"""`refswarm animate`: a real run directory becomes a GIF with one frame per 1/fps of playback."""

from __future__ import annotations

import math

import numpy as np
from PIL import Image

from refswarm.missions.animate import caption, find_ffmpeg, load_run
from refswarm.missions.cli import main


def test_animate_writes_the_expected_frames_and_captions(tmp_path, capsys):
    run_dir = tmp_path / "run"
    code = main(["run", "target-detection", "--transport", "inproc", "--quiet",
                 "--duration", "5", "--out", str(run_dir)])  # fmt: skip
    assert code in (0, 1)
    capsys.readouterr()
    t = np.unique(np.loadtxt(run_dir / "telemetry.csv", delimiter=",", skiprows=1)[:, 0])
    assert main(["animate", str(run_dir), "--format", "gif", "--fps", "10", "--speed", "2"]) == 0
    out = capsys.readouterr().out
    gif = run_dir / "animation.gif"
    expected = math.floor((t[-1] - t[0]) * 10 / 2 + 1e-9) + 1
    assert f"wrote {gif} ({expected} frames" in out and " in " in out
    with Image.open(gif) as im:
        assert im.n_frames == expected == 26  # t = 0, 0.2, ..., 5.0 s
        assert im.info["duration"] == 100
        im.seek(0)
        a = np.asarray(im.convert("RGB")).astype(int)
        im.seek(expected - 1)
        b = np.asarray(im.convert("RGB")).astype(int)
    assert np.abs(a - b).sum() > 0  # the vehicles moved
    run = load_run(run_dir)
    assert len(run.targets) == 1 and run.targets[0][1] > 0 and run.obstacles.shape[0] > 0
    dec = run.decisions[0]  # the investigation order: applied by the master, then the others
    first = min(a["received_s"] for a in dec["applied"].values())
    last = max(a["received_s"] for a in dec["applied"].values())
    assert last > first
    mid = caption(run.decisions, run.task_names, 0.5 * (first + last))
    assert "orders task" in mid and "pending at" in mid
    assert "pending" not in caption(run.decisions, run.task_names, last + 0.01)
    assert caption(run.decisions, run.task_names, first - 0.01) == ""


def test_animate_writes_an_mp4_with_the_expected_frames_through_a_real_ffmpeg(tmp_path, capsys):
    """``--format mp4`` pipes the same frames into ffmpeg (the one on the PATH, or the static
    build of imageio-ffmpeg, a test dependency): H.264 with one frame per 1/fps of playback,
    counted by decoding the file again."""
    import imageio_ffmpeg  # a test dependency: never skipped

    assert find_ffmpeg() is not None
    run_dir = tmp_path / "run"
    code = main(["run", "target-detection", "--transport", "inproc", "--quiet",
                 "--duration", "3", "--out", str(run_dir)])  # fmt: skip
    assert code in (0, 1)
    capsys.readouterr()
    assert main(["animate", str(run_dir), "--format", "mp4", "--fps", "10", "--speed", "1"]) == 0
    mp4 = run_dir / "animation.mp4"
    assert f"wrote {mp4} (31 frames" in capsys.readouterr().out  # t = 0, 0.1, ..., 3.0 s
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert frames == 31 and abs(seconds - 3.1) < 0.05
    with open(mp4, "rb") as f:
        assert f.read(12)[4:8] == b"ftyp"  # an ISO-BMFF (MP4) file
