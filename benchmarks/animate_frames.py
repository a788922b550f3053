"""Animation cost: refswarm's blitted frames vs matplotlib.animation redrawing every frame.

Both write a Pillow GIF of the same run directory, the same frames and the same artists
(``refswarm.missions.animate.scene``); the baseline is the plain ``FuncAnimation(...).save(...,
writer=PillowWriter)`` path, which draws the whole figure (axes, ticks, legend) for every frame.

    OPENBLAS_NUM_THREADS=1 nice -n 10 .venv/bin/python benchmarks/animate_frames.py RUN_DIR [SPEED]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from refswarm.missions.animate import animate, frame_samples, load_run, scene


def baseline(run_dir: Path, out: Path, fps: float, speed: float, dpi: int) -> int:
    from matplotlib import animation

    run = load_run(run_dir)
    frames = frame_samples(run.t, fps, speed)
    fig, _, moving, cap, update = scene(run, frames, fps, speed, dpi)
    for a in [*moving, cap]:
        a.set_animated(False)
    anim = animation.FuncAnimation(fig, update, frames=len(frames), blit=False)
    anim.save(str(out), writer=animation.PillowWriter(fps=fps), dpi=dpi)
    return len(frames)


def main() -> None:
    run_dir = Path(sys.argv[1])
    speed = float(sys.argv[2]) if len(sys.argv) > 2 else 5.0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.process_time()
        n_base = baseline(run_dir, Path(tmp) / "base.gif", 10.0, speed, 72)
        t_base = time.process_time() - t0
        t0 = time.process_time()
        path, n_new, _ = animate(run_dir, Path(tmp) / "new.gif", fps=10.0, speed=speed, fmt="gif")
        t_new = time.process_time() - t0
        size_base = (Path(tmp) / "base.gif").stat().st_size
        size_new = path.stat().st_size
    print(f"frames: {n_base} (baseline) / {n_new} (refswarm)")
    print(f"CPU s:  baseline {t_base:.2f}  refswarm {t_new:.2f}  ratio x{t_base / t_new:.1f}")
    print(f"bytes:  baseline {size_base}  refswarm {size_new}")


if __name__ == "__main__":
    main()
