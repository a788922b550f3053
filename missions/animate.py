"""``refswarm animate RUN_DIR``: a run directory as an animated GIF (or MP4 with ffmpeg).

Drawn in the frame of Figures 10.3-10.6 (inertial y horizontal, x up): each vehicle's actual
position (filled dot, grey once lost), its own reference (hollow circle, with a short trail),
its desired point (green cross), obstacles (black), targets with their detection radius
(dotted) and identification radius.  Each decision appears as a caption from the moment the
first vehicle applies it, listing when every vehicle applied it (a late receiver rewinds to the
decision's time stamp, Section 10.2).

Frame ``k`` shows simulated time ``t0 + k * speed / fps`` (the latest telemetry sample at or
before it), so a run of ``T`` seconds has ``floor(T * fps / speed) + 1`` frames.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CAPTION_S = 4.0  # how long a decision's caption stays, simulated seconds
TRAIL_S = 5.0
SWATCH = ("tab:blue", "green", "red", "black", "0.6", "white", "0.3")


@dataclass
class RunData:
    """What an animation needs from a run directory."""

    name: str
    t: np.ndarray  # (s,) sample times
    ids: list[int]
    actual: np.ndarray  # (s, n, dim)
    ref: np.ndarray
    desired: np.ndarray
    alive: np.ndarray  # (s, n) bool
    obstacles: np.ndarray  # (m, dim)
    targets: list[tuple[np.ndarray, float, float]]  # position, detection, identification radius
    decisions: list[dict]
    task_names: dict[int, str]


def load_run(run_dir: Path) -> RunData:
    """Read ``telemetry.csv``, ``decisions.json`` and ``mission.yaml`` of a run directory."""
    from refswarm.missions.loader import parse

    tel = run_dir / "telemetry.csv"
    if not tel.exists():
        raise FileNotFoundError(f"{run_dir}: no telemetry.csv (is it a run directory?)")
    with open(tel, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(tel, delimiter=",", skiprows=1, ndmin=2)
    col = {c: i for i, c in enumerate(header)}
    axes = [a for a in "xyz" if f"p{a}" in col]
    ids = sorted({int(v) for v in data[:, col["vehicle"]]})
    n = len(ids)
    if data.shape[0] % n:
        raise ValueError(f"{tel}: rows are not whole samples of {n} vehicles")
    s = data.shape[0] // n
    block = data.reshape(s, n, -1)

    def take(prefix: str) -> np.ndarray:
        return block[:, :, [col[f"{prefix}{a}"] for a in axes]]

    mission_text = (run_dir / "mission.yaml").read_text()
    mission, _ = parse(mission_text, str(run_dir / "mission.yaml"))
    dim = len(axes)
    obstacles = np.array([o[:dim] for o in mission.obstacles], dtype=float).reshape(-1, dim)
    targets = [
        (np.array(t.position[:dim], dtype=float), t.detection_radius, t.identification_radius)
        for t in mission.targets
    ]
    dec_path = run_dir / "decisions.json"
    decisions = json.loads(dec_path.read_text())["decisions"] if dec_path.exists() else []
    return RunData(
        name=mission.name,
        t=block[:, 0, col["t"]],
        ids=ids,
        actual=take("p"),
        ref=take("ref_"),
        desired=take("des_"),
        alive=block[:, :, col["alive"]] > 0.5,
        obstacles=obstacles,
        targets=targets,
        decisions=decisions,
        task_names={t.number: t.name for t in mission.tasks},
    )


def frame_samples(t: np.ndarray, fps: float, speed: float) -> np.ndarray:
    """Index of the sample shown in each frame (see the module docstring)."""
    n = int(math.floor((t[-1] - t[0]) * fps / speed + 1e-9)) + 1
    want = t[0] + np.arange(n) * speed / fps
    return np.clip(np.searchsorted(t, want + 1e-9, side="right") - 1, 0, len(t) - 1)


def caption(dec: list[dict], task_names: dict[int, str], now: float) -> str:
    """The captions of the decisions applied by someone within the last CAPTION_S seconds."""
    lines = []
    for d in dec:
        times = {int(v): a["received_s"] for v, a in d["applied"].items()}
        if not times:
            continue
        first = min(times.values())
        if not first <= now < first + CAPTION_S:
            continue
        who = ", ".join(str(v) for v in d.get("vehicles") or []) or "all"
        done = sorted(v for v, r in times.items() if r <= now)
        wait = sorted(v for v, r in times.items() if r > now)
        name = task_names.get(d["task"], "?")
        text = f"t={d['stamp_s']:.2f} s: {d['issuer']} orders task {d['task']} '{name}' ({who})"
        text += f"; applied by {','.join(map(str, done))}"
        if wait:
            text += f", pending at {','.join(map(str, wait))}"
        lines.append(text)
    return "\n".join(lines[-3:])


def _limits(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    pts = [run.actual.reshape(-1, run.actual.shape[2]), run.desired.reshape(-1, run.ref.shape[2])]
    pts.append(run.ref.reshape(-1, run.ref.shape[2]))
    if run.obstacles.size:
        pts.append(run.obstacles)
    pts += [p[None, :] for p, _, _ in run.targets]
    allp = np.concatenate(pts)[:, :2]
    lo, hi = allp.min(axis=0) - 2.0, allp.max(axis=0) + 2.0
    mid, half = 0.5 * (lo + hi), np.maximum(0.5 * (hi - lo), 8.0)
    return mid - half, mid + half


def animate(
    run_dir: str | Path,
    out: str | Path | None = None,
    *,
    fps: float = 10.0,
    speed: float | None = None,
    fmt: str = "auto",
    dpi: int = 72,
) -> tuple[Path, int, float]:
    """Write the animation; returns (file, frame count, seconds it took).

    ``speed``: simulated seconds per second of animation (default: the run fits in 30 s,
    at least real time).  ``fmt``: ``gif``, ``mp4`` (needs ffmpeg) or ``auto`` (MP4 when
    :func:`find_ffmpeg` finds one, else GIF).  The static parts are drawn once; each frame redraws
    only the moving artists (blitting on the Agg canvas), and Pillow or ffmpeg encodes.
    """
    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    run = load_run(run_dir)
    span = float(run.t[-1] - run.t[0])
    if speed is None:
        speed = max(1.0, span / 30.0)
    if not (fps > 0 and speed > 0):
        raise ValueError("--fps and --speed must be positive")
    ffmpeg = find_ffmpeg()
    if fmt == "auto":
        fmt = "mp4" if ffmpeg else "gif"
    if fmt == "mp4" and not ffmpeg:
        raise ValueError(
            "MP4 needs ffmpeg: on the PATH, or `pip install 'refswarm[video]'` (or use --format gif)"
        )
    path = Path(out) if out else run_dir / f"animation.{fmt}"
    frames = frame_samples(run.t, fps, speed)
    images = _frames(run, frames, fps, speed, dpi)
    if fmt == "mp4":
        _write_mp4(ffmpeg, path, images, fps)
    else:
        _write_gif(path, images, fps)
    return path, len(frames), time.perf_counter() - t0


def find_ffmpeg() -> str | None:
    """The ffmpeg executable: the one on the PATH, else the static build that the
    ``imageio-ffmpeg`` package ships (the ``video`` extra), else None."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:  # the package without its binary
        return None


def scene(run: RunData, frames: np.ndarray, fps: float, speed: float, dpi: int):
    """The figure, its moving artists and ``update(k)``, which sets them for frame ``k``."""
    from refswarm.missions.reproduce.output import figure

    plt = figure()
    fig, ax = plt.subplots(figsize=(6.0, 6.4), dpi=dpi)
    lo, hi = _limits(run)
    ax.set_xlim(lo[1], hi[1])
    ax.set_ylim(lo[0], hi[0])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("y (m)")
    ax.set_ylabel("x (m)")
    ax.grid(True, lw=0.3)
    th = np.linspace(0, 2 * np.pi, 90)
    if run.obstacles.size:
        ax.plot(
            run.obstacles[:, 1], run.obstacles[:, 0], "o", color="black", ms=5, label="obstacle"
        )
    for i, (p, r_det, r_id) in enumerate(run.targets):
        ax.plot(p[1], p[0], "*", color="red", ms=9, label="target" if i == 0 else None)
        ax.plot(p[1] + r_det * np.sin(th), p[0] + r_det * np.cos(th), ":", color="red", lw=0.7)
        ax.plot(p[1] + r_id * np.sin(th), p[0] + r_id * np.cos(th), "-", color="red", lw=0.5)
    n = len(run.ids)
    kw = {"animated": True}
    trails = [ax.plot([], [], color="tab:blue", lw=0.8, alpha=0.6, **kw)[0] for _ in range(n)]
    (refs,) = ax.plot([], [], "o", mfc="none", mec="tab:blue", ms=8, label="reference", **kw)
    (acts,) = ax.plot([], [], "o", color="tab:blue", ms=4, label="vehicle", **kw)
    (lost,) = ax.plot([], [], "o", color="0.6", ms=4, label="lost", **kw)
    (des,) = ax.plot([], [], "x", color="green", ms=6, label="desired", **kw)
    labels = [ax.text(0, 0, str(i), fontsize=7, **kw) for i in run.ids]
    clock = ax.text(0.5, 1.02, "", transform=ax.transAxes, ha="center", fontsize=10, **kw)
    cap = fig.text(0.02, 0.01, "", fontsize=7, va="bottom", family="monospace", **kw)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.7)
    fig.subplots_adjust(bottom=0.16, top=0.93)
    trail_n = max(1, int(round(TRAIL_S / max(float(np.median(np.diff(run.t))), 1e-9))))

    def update(k: int) -> None:
        s = int(frames[k])
        a = run.alive[s]
        acts.set_data(run.actual[s, a, 1], run.actual[s, a, 0])
        lost.set_data(run.actual[s, ~a, 1], run.actual[s, ~a, 0])
        refs.set_data(run.ref[s, a, 1], run.ref[s, a, 0])
        des.set_data(run.desired[s, a, 1], run.desired[s, a, 0])
        s0 = max(0, s - trail_n)
        for j, line in enumerate(trails):
            line.set_data(run.ref[s0 : s + 1, j, 1], run.ref[s0 : s + 1, j, 0])
            labels[j].set_position((run.actual[s, j, 1] + 0.3, run.actual[s, j, 0] + 0.3))
        now = float(run.t[0] + k * speed / fps)
        clock.set_text(f"{run.name}: t = {now:6.2f} s (x{speed:g})")
        cap.set_text(caption(run.decisions, run.task_names, now))

    return fig, ax, [*trails, refs, acts, lost, des, *labels, clock], cap, update


def _frames(run: RunData, frames: np.ndarray, fps: float, speed: float, dpi: int):
    """Yield each frame as an (h, w, 4) uint8 RGBA array (static parts drawn once)."""
    from refswarm.missions.reproduce.output import figure

    fig, ax, moving, cap, update = scene(run, frames, fps, speed, dpi)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    try:
        for k in range(len(frames)):
            update(k)
            canvas.restore_region(background)
            for artist in moving:
                ax.draw_artist(artist)
            fig.draw_artist(cap)
            yield np.asarray(canvas.buffer_rgba()).copy()
    finally:
        figure().close(fig)


def _write_gif(path: Path, images, fps: float) -> None:
    """Pillow GIF: one palette (from the first frame) for all frames, unchanged pixels reused."""
    import matplotlib.colors as mcolors
    from PIL import Image

    it = iter(images)
    first = next(it)
    # the palette comes from the first frame and a swatch of every colour the artists use
    # (a vehicle or desired point absent from the first frame keeps its colour)
    swatch = np.zeros((8, first.shape[1], 4), dtype=np.uint8)
    colours = [mcolors.to_rgba_array(c)[0] for c in SWATCH]
    for i, c in enumerate(colours):
        swatch[:, i * 8 : i * 8 + 8] = np.round(255 * c)
    seed = Image.fromarray(np.concatenate([first] + [swatch] * 20)).convert("RGB")
    pal = seed.quantize(colors=64, method=Image.Quantize.MEDIANCUT)

    def q(frame):
        return Image.fromarray(frame).convert("RGB").quantize(palette=pal, dither=Image.Dither.NONE)

    head = q(first)
    head.save(path, save_all=True, append_images=[q(f) for f in it], duration=round(1000 / fps),
              loop=0, optimize=False, disposal=1)  # fmt: skip


def _write_mp4(ffmpeg: str, path: Path, images, fps: float) -> None:
    """H.264 through an ffmpeg pipe of raw RGBA frames (even size padded for yuv420p)."""
    import subprocess

    it = iter(images)
    first = next(it)
    h, w = first.shape[:2]
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
           "-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-", "-vf",
           "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-vcodec", "libx264", "-pix_fmt", "yuv420p",
           str(path)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE)
    try:
        proc.stdin.write(first.tobytes())
        for f in it:
            proc.stdin.write(f.tobytes())
    finally:
        proc.stdin.close()
        if proc.wait() != 0:
            raise OSError(f"ffmpeg exited with status {proc.returncode}")


__all__ = ["RunData", "animate", "caption", "find_ffmpeg", "frame_samples", "load_run", "scene"]
