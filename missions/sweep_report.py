"""A sweep's reports from its ``runs.csv`` rows: ``summary.md``, ``junit.xml`` and figures.

A *cell* is one combination of every parameter except the seed; its pass rate carries a 95 %
Wilson score interval (Wilson 1927), which stays inside [0, 1] and is honest for few runs and
for rates near 0 or 1, where the normal approximation is not.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import Counter, defaultdict
from collections.abc import Sequence
from pathlib import Path

Z95 = 1.959963984540054
#: Metrics shown by default: (column, "min" or "max" is the worst, label).
DEFAULT_METRICS = ("min_separation_m", "tracking_rms_m", "comm_bytes")
WORST = {
    "min_separation_m": min,
    "min_obstacle_clearance_m": min,
    "final_min_separation_m": min,
    "targets_identified": min,
    "bandwidth_saving": min,
}


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n`` (``(0, 1)`` when ``n = 0``)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def _num(text: str) -> float | None:
    try:
        v = float(text)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def cell_columns(plan) -> list[str]:
    """The parameter columns that define a cell: mission and every axis except the seed."""
    return ["mission"] + [c for c in plan.columns if c in plan.spec.swept_axes() and c != "seed"]


def cells(rows: list[dict], cols: Sequence[str]) -> dict[tuple, list[dict]]:
    out: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        out[tuple(r[c] for c in cols)].append(r)
    return dict(out)


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v:.4g}"


def worst(rows: list[dict], metric: str) -> float | None:
    vals = [v for v in (_num(r.get(f"m:{metric}")) for r in rows) if v is not None]
    if not vals:
        return None
    return WORST.get(metric, max)(vals)


def summary_md(rows: list[dict], plan, command: str, metrics: Sequence[str], complete: bool) -> str:
    cols = cell_columns(plan)
    n = len(rows)
    by = Counter(r["status"] for r in rows)
    lines = ["# Sweep summary", ""]
    if command:
        lines += ["```", command, "```", ""]
    state = "complete" if complete else f"INCOMPLETE ({n} of {len(plan.runs)} runs finished)"
    lines.append(
        f"{n} runs ({state}): {by['passed']} passed, {by['failed']} failed, "
        f"{by['error']} crashed.  Pass rates carry a 95 % Wilson score interval; "
        "an empty parameter is the mission file's own value."
    )
    lines.append("")
    heads = [c.removeprefix("set:") for c in cols] + ["runs", "passed", "pass rate", "95 % CI"]
    heads += [f"worst {m}" for m in metrics] + ["failing criteria (runs)"]
    lines.append("| " + " | ".join(heads) + " |")
    lines.append("|" + "---|" * len(heads))
    for key, rs in cells(rows, cols).items():
        k = sum(r["status"] == "passed" for r in rs)
        lo, hi = wilson(k, len(rs))
        crit = Counter(c for r in rs for c in r["failed_criteria"].split(";") if c)
        errs = sum(r["status"] == "error" for r in rs)
        fails = ", ".join(f"{c} ({m})" for c, m in crit.most_common())
        if errs:
            fails = (fails + ", " if fails else "") + f"crashed ({errs})"
        cells_ = list(key) + [str(len(rs)), str(k), f"{k / len(rs):.0%}", f"{lo:.0%}-{hi:.0%}"]
        cells_ += [_fmt(worst(rs, m)) for m in metrics] + [fails or "-"]
        lines.append("| " + " | ".join(cells_) + " |")
    crit = Counter(c for r in rows for c in r["failed_criteria"].split(";") if c)
    if crit:
        lines += ["", "## Failing criteria over all runs", ""]
        lines += [f"- `{c}`: {m} of {n} runs" for c, m in crit.most_common()]
    errors = [r for r in rows if r["status"] == "error"]
    if errors:
        lines += ["", "## Crashed runs", ""]
        lines += [f"- `{r['key']}`: {r['error']}" for r in errors[:50]]
    figs = ["heatmap.png", "metrics.png"]
    lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figs]
    return "\n".join(lines) + "\n"


def junit_xml(rows: list[dict], plan, timings: dict[str, float]) -> bytes:
    """One ``<testcase>`` per run (``classname`` = mission), failures and crashes counted."""
    by = Counter(r["status"] for r in rows)
    suite = ET.Element(
        "testsuite",
        name="refswarm-sweep",
        tests=str(len(rows)),
        failures=str(by["failed"]),
        errors=str(by["error"]),
        skipped="0",
        time=f"{sum(timings.values()):.3f}",
    )
    param_cols = [c for c in plan.columns if c in _axes() or c.startswith("set:")]
    for r in rows:
        label = ", ".join(f"{c}={r[c]}" for c in param_cols if r.get(c, "") != "")
        case = ET.SubElement(
            suite,
            "testcase",
            classname=f"sweep.{r['mission']}",
            name=f"{r['key']} [{label}]",
            time=f"{timings.get(r['key'], 0.0):.3f}",
        )
        if r["status"] == "failed":
            msg = "failed criteria: " + r["failed_criteria"].replace(";", ", ")
            ET.SubElement(case, "failure", message=msg, type="CriteriaFailed").text = msg
        elif r["status"] == "error":
            ET.SubElement(case, "error", message=r["error"], type="RunCrashed").text = r["error"]
    root = ET.Element("testsuites")
    root.append(suite)
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def _axes() -> tuple[str, ...]:
    from refswarm.missions.sweep import AXES

    return AXES


def heatmap_axes(plan, chosen: Sequence[str] | None) -> list[str]:
    """Two (or one) axes of the pass-rate map: the chosen ones, else the first swept ones."""
    swept = [a for a in plan.spec.swept_axes() if a != "seed"]
    if chosen:
        cols = [c if c in plan.columns else f"set:{c}" for c in chosen]
        bad = [c for c in cols if c not in plan.columns or c in ("seed",)]
        if bad:
            from refswarm.missions.sweep import SweepError

            raise SweepError(f"--heatmap: {bad[0]!r} is not a parameter column of runs.csv")
        return cols[:2]
    return swept[:2]


def _value_key(text: str):
    v = _num(text)
    return (0, v, "") if v is not None else (1, 0.0, text)


def plot_heatmap(path: Path, rows: list[dict], axes: list[str]) -> None:
    """Pass rate over ``axes`` (x, then y), one panel per mission, k/n written in each cell."""
    from refswarm.missions.reproduce.output import figure

    plt = figure()
    missions = sorted({r["mission"] for r in rows})
    xa = axes[0]
    ya = axes[1] if len(axes) > 1 else None
    xs = sorted({r[xa] for r in rows}, key=_value_key)
    ys = sorted({r[ya] for r in rows}, key=_value_key) if ya else [""]
    fig, axs = plt.subplots(
        1, len(missions), figsize=(1.2 + 1.1 * len(xs) * len(missions), 1.6 + 0.6 * len(ys)),
        squeeze=False,
    )  # fmt: skip
    im = None
    for ax, m in zip(axs[0], missions, strict=True):
        import numpy as np

        rate = np.full((len(ys), len(xs)), np.nan)
        for i, yv in enumerate(ys):
            for j, xv in enumerate(xs):
                rs = [
                    r for r in rows if r["mission"] == m and r[xa] == xv and (not ya or r[ya] == yv)
                ]
                if rs:
                    k = sum(r["status"] == "passed" for r in rs)
                    rate[i, j] = k / len(rs)
                    lo, hi = wilson(k, len(rs))
                    ax.text(j, i, f"{k}/{len(rs)}\n{lo:.0%}-{hi:.0%}", ha="center", va="center",
                            fontsize=7, color="white" if rate[i, j] < 0.5 else "black")  # fmt: skip
        im = ax.imshow(rate, vmin=0, vmax=1, cmap="RdYlGn", origin="lower", aspect="auto")
        ax.set_xticks(range(len(xs)), [x or "file" for x in xs])
        ax.set_yticks(range(len(ys)), [y or "file" for y in ys])
        ax.set_xlabel(xa.removeprefix("set:"))
        if ya:
            ax.set_ylabel(ya.removeprefix("set:"))
        ax.set_title(m, fontsize=9)
    fig.colorbar(im, ax=axs[0].tolist(), label="pass rate (other parameters pooled)")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_metrics(path: Path, rows: list[dict], metrics: Sequence[str], by: str | None) -> None:
    """Distribution of each metric (box plots) per mission and value of the ``by`` axis."""
    from refswarm.missions.reproduce.output import figure

    plt = figure()
    groups = sorted({(r["mission"], r[by] if by else "") for r in rows},
                    key=lambda g: (g[0], _value_key(g[1])))  # fmt: skip
    fig, axs = plt.subplots(len(metrics), 1, figsize=(max(5, 0.6 * len(groups) + 2), 2.3 * len(metrics)),
                            squeeze=False)  # fmt: skip
    for ax, m in zip(axs[:, 0], metrics, strict=True):
        data, labels = [], []
        for mission, v in groups:
            vals = [
                _num(r.get(f"m:{m}"))
                for r in rows
                if r["mission"] == mission and (not by or r[by] == v)
            ]
            data.append([x for x in vals if x is not None] or [float("nan")])
            labels.append(f"{mission}\n{by.removeprefix('set:')}={v or 'file'}" if by else mission)
        ax.boxplot(data)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=6)
        ax.set_ylabel(m, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def check_options(plan, heatmap: Sequence[str] | None, metrics: Sequence[str] | None) -> None:
    """Raise SweepError for a bad ``--heatmap`` or ``--metrics`` before any run starts."""
    from refswarm.missions.sweep import SweepError, metric_columns

    heatmap_axes(plan, heatmap)
    bad = [m for m in metrics or () if m not in metric_columns()]
    if bad:
        raise SweepError(f"--metrics: unknown metric {bad[0]!r}")


def write_reports(
    out: Path,
    rows: list[dict],
    plan,
    *,
    command: str = "",
    heatmap: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
    complete: bool = True,
) -> None:
    """``summary.md``, ``junit.xml``, ``heatmap.png`` (if an axis is swept), ``metrics.png``."""
    from refswarm.missions.sweep import SweepError, metric_columns

    metrics = list(metrics or DEFAULT_METRICS)
    bad = [m for m in metrics if m not in metric_columns()]
    if bad:
        raise SweepError(f"--metrics: unknown metric {bad[0]!r}")
    timings = {}
    tpath = out / "timings.csv"
    if tpath.exists():
        for line in tpath.read_text().splitlines()[1:]:
            parts = line.split(",")
            if len(parts) == 3 and _num(parts[2]) is not None:
                timings[parts[0]] = float(parts[2])
    (out / "junit.xml").write_bytes(junit_xml(rows, plan, timings))
    axes = heatmap_axes(plan, heatmap)
    if rows and axes:
        plot_heatmap(out / "heatmap.png", rows, axes)
    if rows:
        plot_metrics(out / "metrics.png", rows, metrics, axes[0] if axes else None)
    text = summary_md(rows, plan, command, metrics, complete)
    if not axes:
        text = text.replace(
            "![heatmap.png](heatmap.png)", "(no swept axis besides the seed: no heat map)"
        )
    (out / "summary.md").write_text(text)
