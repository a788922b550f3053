"""Where a sweep's runs execute: a local process pool, or an existing Dask cluster.

Both take the same task dictionaries and call :func:`refswarm.missions.sweep.execute` once per
task, so a sweep gives the same ``runs.csv`` on either.  ``finished(task, result)`` is called
in the calling process as each run ends, in completion order.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context

Finished = Callable[[dict, dict], None]


def _crash_result(task: dict, error: str) -> dict:
    """The row of a run whose worker died or whose task raised outside the run itself."""
    p = task["params"]
    row = {"key": task["key"], "mission": task["filename"].rsplit(".", 1)[0]}
    row.update(
        {
            k: "" if v is None else (repr(v) if isinstance(v, float) else str(v))
            for k, v in p.items()
        }
    )
    row.update(status="error", exit_code="3", score="", failed_criteria="", error=error[:500])
    return {"row": row, "archive": None, "wall_s": 0.0, "host": ""}


def _stop(pool: ProcessPoolExecutor) -> None:
    """Stop the pool now: queued runs are cancelled, running ones are killed."""
    procs = list(getattr(pool, "_processes", {}).values())  # no public API before 3.14
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)


def on_pool(workers: int, tasks: list[dict], finished: Finished) -> None:
    """Run ``tasks`` on ``workers`` spawned processes (SIGINT is handled here, not in them).

    A worker that dies (killed, out of memory, a crash in native code) marks its runs as
    errors; a new pool takes the remaining ones.
    """
    from refswarm.missions.sweep import _ignore_sigint, execute

    todo = list(tasks)
    while todo:
        pool = ProcessPoolExecutor(
            max_workers=max(1, min(workers, len(todo))),
            mp_context=get_context("spawn"),
            initializer=_ignore_sigint,
        )
        pending: dict[Future, dict] = {}
        queue = list(todo)
        todo = []
        broken = False
        try:
            # keep a short queue so that Ctrl-C or a dead worker loses little
            while queue or pending:
                while queue and len(pending) < 2 * workers and not broken:
                    t = queue.pop(0)
                    pending[pool.submit(execute, t)] = t
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    task = pending.pop(fut)
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        result = _crash_result(task, "the worker process died during the run")
                    except Exception as exc:  # noqa: BLE001 - e.g. a task that cannot be pickled
                        result = _crash_result(task, f"{type(exc).__name__}: {exc}")
                    finished(task, result)
                if broken:
                    for task in pending.values():
                        finished(task, _crash_result(task, "the worker process died"))
                    pending.clear()
                    todo = queue
                    break
        except BaseException:
            _stop(pool)
            raise
        pool.shutdown(wait=True)


def on_dask(address: str, tasks: list[dict], finished: Finished) -> None:
    """Run ``tasks`` on the Dask cluster whose scheduler is at ``address`` (``tcp://H:8786``).

    The workers need refswarm installed (the same version); run directories that are kept
    come back zipped, so the workers need no shared file system.
    """
    try:
        from distributed import Client, as_completed
    except ImportError:
        from refswarm.missions.sweep import SweepError

        raise SweepError(
            "--scheduler needs Dask distributed: pip install 'refswarm[cluster]'"
        ) from None
    from refswarm.missions.sweep import SweepError, execute

    try:
        client = Client(address, timeout=float(os.environ.get("REFSWARM_DASK_TIMEOUT", "20")))
    except (OSError, TimeoutError) as exc:
        raise SweepError(
            f"--scheduler {address}: cannot reach the Dask scheduler ({exc})"
        ) from None
    futures = {}
    try:
        for t in tasks:
            fut = client.submit(execute, t, key=f"refswarm-run-{t['key']}", pure=False)
            futures[fut.key] = (fut, t)
        for fut in as_completed([f for f, _ in futures.values()]):
            task = futures[fut.key][1]
            try:
                result = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker, a lost connection, ...
                result = _crash_result(task, f"{type(exc).__name__}: {exc}")
            finished(task, result)
            fut.release()
    finally:
        client.cancel([f for f, _ in futures.values()], force=True)
        client.close()
