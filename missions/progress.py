"""The progress bar of a run (rich): simulated time, real-time factor and team messages.

Fed by :func:`refswarm.missions.rundir.simulate`'s ``progress(info)`` callback, which gives the
same fields on both transports.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def progress_bar(title: str) -> Iterator[Callable[[dict], None]]:
    """A rich progress bar for the duration of the ``with`` block; yields its callback."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        transient=False,
    ) as bar:
        task = bar.add_task(title, total=1.0, info="")

        def update(info: dict) -> None:
            t = info["t"]
            bar.update(
                task,
                completed=info["fraction"],
                info=f"t={t:6.1f}/{info['duration']:.0f} s  x{t / max(info['wall'], 1e-9):5.1f} RT"
                f"  {info['messages']} team messages",
            )

        yield update


__all__ = ["progress_bar"]
