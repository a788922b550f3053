"""Every Chapters 7-9 ``refswarm reproduce`` writer runs here, on a 0.05-s horizon.

The printed horizons take 28-154 s each (their criteria are tested on shortened runs
elsewhere); even 1 s is 44 s for the high-bandwidth runs of Examples 8.5.2 and 9.5.2, so
``ch7_9.HORIZON_S`` cuts every run to 0.05 s (6 samples) and the test checks what the writer
ships: the figure, the documented CSV columns of the main run and of every labelled extra run,
and metrics that name each run with the horizon it had.
"""

import csv
import json
import math
import struct

import pytest

from refswarm.missions.reproduce import ch7_9
from refswarm.missions.reproduce.registry import examples, reproduce

NAMES = (
    "ch7-ex1", "ch7-ex2", "ch7-ex3", "ch7-quantized", "ch8-ex1",
    "ch8-ex2", "ch8-ex3", "ch9-ex1", "ch9-ex2", "ch9-ex3",
)  # fmt: skip

#: the extra runs each writes as trajectory_<label>.csv
EXTRA = {
    "ch7-ex1": set(),
    "ch7-ex2": {"as_printed"},
    "ch7-ex3": {"theta1_32_printed"},
    "ch7-quantized": {
        "quantised_filtered_zoh1kHz_noise",
        "quantised_unfiltered",
        "unquantised",
    },
    "ch8-ex1": set(),
    "ch8-ex2": {"HB"},
    "ch8-ex3": {"theta1_32_printed"},
    "ch9-ex1": {"B20", "B40", "modified"},
    "ch9-ex2": {"HB"},
    "ch9-ex3": {"theta1_32_printed"},
}

HORIZON = 0.05


def test_all_names_registered():
    table = examples()
    assert [n for n in table if n.startswith(("ch7-", "ch8-", "ch9-"))] == list(NAMES)
    assert all(table[n].title for n in NAMES)


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def _check_csv(path, chapter: str) -> list[str]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    # the documented columns (module docstring of ch7_9)
    assert header[0] == "t" and {"x1", "xhat1", "eps1"} <= set(header), (path.name, header)
    if chapter == "ch9":
        assert "v1" in header, header  # the predictor state
    if chapter in ("ch8", "ch9"):
        assert {"y_d1", "u1"} <= set(header), header  # tracking a reference
    values = [[float(v) for v in r] for r in rows[1:]]
    assert len(values) == round(HORIZON / ch7_9.SAMPLE) + 1
    t = [r[0] for r in values]
    assert t[0] == 0.0 and t == sorted(t) and t[-1] == pytest.approx(HORIZON)
    assert all(math.isfinite(v) for r in values for v in r)
    return header


def _run_infos(metrics) -> list[dict]:
    """Every ``run`` block (label, h, horizon, ...) in the metrics, however nested."""
    if isinstance(metrics, dict):
        found = [metrics["run"]] if isinstance(metrics.get("run"), dict) else []
        return found + [r for v in metrics.values() for r in _run_infos(v)]
    if isinstance(metrics, list):
        return [r for v in metrics for r in _run_infos(v)]
    return []


@pytest.mark.parametrize("name", NAMES)
def test_writer_ships_figure_csv_labels_and_metrics(name, tmp_path, monkeypatch):
    monkeypatch.setattr(ch7_9, "HORIZON_S", HORIZON)
    metrics = reproduce(name, tmp_path)
    width, height = _png_size((tmp_path / "figure.png").read_bytes())
    assert width >= 400 and height >= 300  # a real canvas (measured 500 x 400 and larger)
    chapter = name[:3]
    main = _check_csv(tmp_path / "trajectory.csv", chapter)
    extra = {p.stem.removeprefix("trajectory_") for p in tmp_path.glob("trajectory_*.csv")}
    assert extra == EXTRA[name]
    for label in extra:
        assert _check_csv(tmp_path / f"trajectory_{label}.csv", chapter) == main
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved == json.loads(json.dumps(metrics))
    runs = _run_infos(saved)
    assert runs and all(r["horizon"] == HORIZON and r["diverged_at"] is None for r in runs)
    labels = {r["label"] for r in runs}
    for label in extra:  # every extra file is a labelled run of the metrics
        assert any(lab.startswith(label) or label.startswith(lab) for lab in labels), labels
