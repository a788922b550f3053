"""``refswarm reproduce --all``: every reproduction, then an index with figures and verdicts.

Each reproduction runs in its own process (two at a time by default: one per core) into
``OUT/<name>/`` (figure.png, trajectory.csv, metrics.json, plus ``gallery.json`` with its
status and wall time).  ``index.md`` and ``index.html`` then show, per name, the figure, the
dissertation's printed numbers or claims next to our metrics, and the verdict of
:mod:`refswarm.missions.reproduce.claims`.
"""

from __future__ import annotations

import html
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

from refswarm.missions.reproduce.claims import (
    CLAIMS,
    NOT_AS_PRINTED,
    Check,
    Claim,
)

NOT_REPRODUCED = "NOT reproduced"
NOT_RUN = "not run"


def _one(name: str, out: str) -> dict:
    """Run one reproduction (in a worker process); never raises."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from refswarm.missions.reproduce.registry import reproduce

    t0 = time.perf_counter()
    try:
        reproduce(name, Path(out) / name)
        status, error = "ok", ""
    except Exception as exc:  # noqa: BLE001 - a failed reproduction is a gallery entry
        status, error = "error", f"{type(exc).__name__}: {exc}"
    info = {"status": status, "error": error, "wall_s": round(time.perf_counter() - t0, 2)}
    (Path(out) / name).mkdir(parents=True, exist_ok=True)
    (Path(out) / name / "gallery.json").write_text(json.dumps(info, indent=2) + "\n")
    return info


def finished(out: Path, name: str) -> bool:
    """A previous run of ``name`` in ``out`` that can be reused by ``--resume``."""
    d = out / name
    if not (d / "metrics.json").exists():
        return False
    g = d / "gallery.json"
    return not g.exists() or json.loads(g.read_text()).get("status") == "ok"


def run_all(
    out: Path,
    names: Sequence[str],
    *,
    jobs: int = 2,
    resume: bool = False,
    progress: Callable[[str, dict, int, int], None] | None = None,
) -> dict[str, dict]:
    """Run ``names`` into ``out``, ``jobs`` at a time; returns name -> gallery.json content."""
    out.mkdir(parents=True, exist_ok=True)
    todo = [n for n in names if not (resume and finished(out, n))]
    results: dict[str, dict] = {n: {"status": "ok", "reused": True} for n in names if n not in todo}
    done = len(results)
    if not todo:
        return results
    with ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=get_context("spawn")) as pool:
        pending = {pool.submit(_one, n, str(out)): n for n in todo}
        try:
            while pending:
                ready, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in ready:
                    name = pending.pop(fut)
                    try:
                        results[name] = fut.result()
                    except Exception as exc:  # noqa: BLE001 - e.g. a worker that died
                        results[name] = {"status": "error", "error": f"{type(exc).__name__}: {exc}"}
                    done += 1
                    if progress:
                        progress(name, results[name], done, len(names))
        except KeyboardInterrupt:
            for fut in pending:
                fut.cancel()
            raise
    return results


# ----------------------------------------------------------------------------- verdicts
def lookup(metrics: dict, path: str):
    """``metrics["a"]["b.c"]``-style lookup of a dotted path (keys may contain dots)."""
    cur = metrics
    parts = path.split(".")
    i = 0
    while i < len(parts):
        if not isinstance(cur, dict):
            return None
        for j in range(len(parts), i, -1):
            key = ".".join(parts[i:j])
            if key in cur:
                cur = cur[key]
                i = j
                break
        else:
            return None
    return cur


def check(metrics: dict, c: Check) -> tuple[bool, object]:
    """(passed, our value) of one check."""
    v = lookup(metrics, c.metric)
    num = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if c.op == "true":
        return v is True, v
    if c.op == "false":
        return v is False, v
    if c.op == "set":
        return num, v
    if not num:
        return False, v
    if c.op == "<=":
        return v <= c.value, v
    if c.op == ">=":
        return v >= c.value, v
    if c.op == "~":
        return abs(v - c.value) <= c.tol, v
    raise ValueError(f"unknown check {c.op!r}")


def own_criteria(metrics: dict) -> dict[str, bool]:
    """The reproduction's own acceptance criteria (``criteria`` blocks, ``passed``)."""
    out = {}

    def walk(d: dict, pre: str) -> None:
        for k, v in d.items():
            if k == "open_targets":
                continue
            if isinstance(v, dict):
                walk(v, f"{pre}{k}.")
            elif "criteria." in f"{pre}{k}" and isinstance(v, bool):
                out[f"{pre}{k}"] = v

    walk(metrics, "")
    if isinstance(metrics.get("passed"), bool):
        out["passed"] = metrics["passed"]
    return out


@dataclass
class Entry:
    name: str
    title: str
    claim: Claim | None
    verdict: str
    rows: list[tuple[str, str, str, str]]  # check, printed/limit, ours, ok
    failed_own: list[str]
    info: dict
    figure: str | None


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v[:6]) + (", ..." if len(v) > 6 else "") + "]"
    return str(v)


def _limit(c: Check) -> str:
    if c.op == "~":
        return f"{c.value:g} +- {c.tol:g}"
    if c.op in ("true", "false"):
        return c.op
    if c.op == "set":
        return "happens"
    return f"{c.op} {c.value:g}"


def evaluate(out: Path, name: str, title: str, info: dict | None) -> Entry:
    claim = CLAIMS.get(name)
    d = out / name
    fig = f"{name}/figure.png" if (d / "figure.png").exists() else None
    if not (d / "metrics.json").exists() or (info or {}).get("status") == "error":
        err = (info or {}).get("error", "")
        verdict = f"{NOT_REPRODUCED} (the run failed: {err})" if err else NOT_RUN
        return Entry(name, title, claim, verdict, [], [], info or {}, fig)
    metrics = json.loads((d / "metrics.json").read_text())
    rows = []
    ok_all = True
    for c in claim.checks if claim else ():
        ok, v = check(metrics, c)
        # an open target of a "not reproducible" entry is evidence, not a regression
        ok_all &= ok or claim.verdict == NOT_AS_PRINTED
        rows.append((c.printed or c.metric, _limit(c), _fmt(v), "yes" if ok else "no"))
    for key in claim.extra if claim else ():
        rows.append((key, "", _fmt(lookup(metrics, key)), ""))
    own = own_criteria(metrics)
    failed_own = [k for k, v in own.items() if not v]
    if claim is None:
        verdict = "no claim recorded"
    elif failed_own or not ok_all:
        verdict = NOT_REPRODUCED
    elif claim.verdict == NOT_AS_PRINTED or any(r[3] == "no" for r in rows):
        verdict = NOT_AS_PRINTED
    else:
        verdict = claim.verdict
    if not info:
        g = d / "gallery.json"
        info = json.loads(g.read_text()) if g.exists() else {}
    return Entry(name, title, claim, verdict, rows, failed_own, info, fig)


# ----------------------------------------------------------------------------- index pages
def verdict_table(entries: list[Entry], link: bool = True) -> list[str]:
    lines = ["| name | dissertation | verdict | stated change or evidence |", "|---|---|---|---|"]
    for e in entries:
        name = f"[{e.name}](#{e.name})" if link else f"`{e.name}`"
        change = e.claim.change if e.claim else ""
        if e.failed_own:
            change = "own criteria failed: " + ", ".join(e.failed_own)
        lines.append(f"| {name} | {e.title} | **{e.verdict}** | {change or '-'} |")
    return lines


def index_md(entries: list[Entry]) -> str:
    counts: dict[str, int] = {}
    for e in entries:
        counts[e.verdict.split(" (")[0]] = counts.get(e.verdict.split(" (")[0], 0) + 1
    lines = ["# Reproduction gallery", ""]
    lines.append(
        f"{len(entries)} reproductions: "
        + ", ".join(f"{n} {v}" for v, n in sorted(counts.items(), key=lambda x: -x[1]))
        + ".  Generated by `refswarm reproduce --all`."
    )
    lines += [""] + verdict_table(entries) + [""]
    for e in entries:
        lines += [f"## {e.name}", "", f"*{e.title}* - **{e.verdict}**", ""]
        if e.claim:
            lines += [f"Printed / claimed: {e.claim.printed}", ""]
            if e.claim.change:
                lines += [f"Stated change: {e.claim.change}", ""]
            if e.claim.docs:
                lines += [f"Reconstruction: `{e.claim.docs}`", ""]
        if e.rows:
            lines += ["| check | dissertation / limit | ours | holds |", "|---|---|---|---|"]
            lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in e.rows] + [""]
        if e.failed_own:
            lines += ["Own criteria that failed: " + ", ".join(e.failed_own), ""]
        if e.info.get("wall_s"):
            lines += [f"Run time: {e.info['wall_s']:.0f} s", ""]
        if e.figure:
            lines += [f"![{e.name}]({e.figure})", ""]
    return "\n".join(lines) + "\n"


def index_html(entries: list[Entry]) -> str:
    esc = html.escape
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>refswarm reproductions</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:"
        "collapse}td,th{border:1px solid #ccc;padding:3px 6px;font-size:13px}img{max-width:100%}"
        ".bad{color:#b00}.ok{color:#070}</style></head><body><h1>Reproduction gallery</h1>",
        "<table><tr><th>name</th><th>dissertation</th><th>verdict</th><th>change / evidence</th></tr>",
    ]
    for e in entries:
        cls = "ok" if e.verdict.startswith("reproduced") else "bad"
        change = e.claim.change if e.claim else ""
        parts.append(
            f"<tr><td><a href='#{esc(e.name)}'>{esc(e.name)}</a></td><td>{esc(e.title)}</td>"
            f"<td class='{cls}'><b>{esc(e.verdict)}</b></td><td>{esc(change)}</td></tr>"
        )
    parts.append("</table>")
    for e in entries:
        parts.append(f"<h2 id='{esc(e.name)}'>{esc(e.name)}</h2><p><i>{esc(e.title)}</i> - "
                     f"<b>{esc(e.verdict)}</b></p>")  # fmt: skip
        if e.claim:
            parts.append(f"<p>Printed / claimed: {esc(e.claim.printed)}</p>")
        if e.rows:
            parts.append("<table><tr><th>check</th><th>dissertation / limit</th><th>ours</th>"
                         "<th>holds</th></tr>")  # fmt: skip
            parts += [
                f"<tr><td>{esc(a)}</td><td>{esc(b)}</td><td>{esc(c)}</td><td>{esc(d)}</td></tr>"
                for a, b, c, d in e.rows
            ]
            parts.append("</table>")
        if e.figure:
            parts.append(f"<p><img src='{esc(e.figure)}' alt='{esc(e.name)}'></p>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_index(out: Path, results: dict[str, dict] | None = None) -> list[Entry]:
    """``index.md``, ``index.html`` and ``verdicts.md`` over every registered reproduction."""
    from refswarm.missions.reproduce.registry import examples

    results = results or {}
    entries = [
        evaluate(
            out,
            name,
            ex.title,
            results.get(name) if not results.get(name, {}).get("reused") else None,
        )
        for name, ex in examples().items()
    ]
    (out / "index.md").write_text(index_md(entries))
    (out / "index.html").write_text(index_html(entries))
    (out / "verdicts.md").write_text(reproductions_md(entries))  # = docs/reproductions.md
    return entries


def reproductions_md(entries: list[Entry]) -> str:
    """The verdict table committed as ``docs/reproductions.md``."""
    lines = [
        "# Reproductions: verdicts",
        "",
        "Generated by `refswarm reproduce --all --out DIR` (the table of DIR/index.md).  A "
        "verdict is *reproduced*, *reproduced with a stated change* (the change is named), "
        "*not reproducible as printed* (the evidence is in the gallery), or *NOT reproduced* "
        "when a run no longer meets its own checks.  The reconstructions behind each change "
        "are in this folder: `ch02-saturation.md`, `ch03-quadrotor.md`, "
        "`ch05-06-marine.md`, `ch07-09-observers.md`, `ch10-cooperative.md`.",
        "",
    ]
    return "\n".join(lines + verdict_table(entries, link=False)) + "\n"


__all__ = ["check", "evaluate", "lookup", "own_criteria", "run_all", "write_index"]
