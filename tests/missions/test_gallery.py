"""`refswarm reproduce --all`: the gallery index covers every registered reproduction."""

from __future__ import annotations

import json

from refswarm.missions.cli import main
from refswarm.missions.reproduce.gallery import NOT_REPRODUCED, run_all, write_index


def test_index_lists_every_name_and_judges_a_real_run(tmp_path, capsys):
    assert main(["reproduce", "--list"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines() if line.strip()]
    assert len(names) > 20
    results = run_all(tmp_path, ["ch5-internal-dynamics"], jobs=1)  # about 4 s
    assert results["ch5-internal-dynamics"]["status"] == "ok"
    entries = {e.name: e for e in write_index(tmp_path, results)}
    md = (tmp_path / "index.md").read_text()
    page = (tmp_path / "index.html").read_text()
    for name in names:
        assert f"| [{name}](#{name}) |" in md and f"<h2 id='{name}'>" in page
    assert list(entries) == names
    e = entries["ch5-internal-dynamics"]
    assert e.verdict == "reproduced with a stated change"
    assert ("a_s (l = 1)", "0.1964 +- 5e-05", "0.1964", "yes") in e.rows
    assert "![ch5-internal-dynamics](ch5-internal-dynamics/figure.png)" in md
    assert (tmp_path / "ch5-internal-dynamics" / "figure.png").stat().st_size > 10_000
    assert entries["ch2-spacecraft"].verdict == "not run"
    table = (tmp_path / "verdicts.md").read_text()
    assert all(f"| `{name}` |" in table for name in names)
    assert (
        "| `ch5-internal-dynamics` | Figure 5.1" in table and "**reproduced with a stated" in table
    )

    # a run that no longer meets the printed number is a regression, not a verdict
    path = tmp_path / "ch5-internal-dynamics" / "metrics.json"
    metrics = json.loads(path.read_text())
    metrics["a_s_l1"] = 0.21
    path.write_text(json.dumps(metrics))
    again = {e.name: e for e in write_index(tmp_path)}
    assert again["ch5-internal-dynamics"].verdict == NOT_REPRODUCED
