"""What ``pip install .`` puts into site-packages: one import package, ``refswarm``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("refswarm", "agents", "comms", "dynamics", "missions")


def test_every_package_folder_is_listed_in_pyproject():
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(conf["packages"])
    found = set()
    for top in FOLDERS:
        for init in (ROOT / top).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT).parts
            found.add(".".join(rel if top == "refswarm" else ("refswarm", *rel)))
    assert found == listed


@pytest.mark.slow
def test_a_non_editable_install_holds_only_refswarm(tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", target, ROOT],
        check=True,
        capture_output=True,
    )
    tops = {p.name for p in target.iterdir() if p.name != "bin"}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"refswarm"}
    assert {t for t in tops if t.endswith(".dist-info")} == {
        next(t for t in tops if t.startswith("refswarm-") and t.endswith(".dist-info"))
    }
    assert (target / "refswarm" / "missions" / "library" / "formation-delay.yaml").is_file()
    script = (
        "import refswarm, sys\n"
        "r = refswarm.run_mission('formation-delay', duration=3)\n"
        "print(refswarm.__file__)\n"
        "print(r.metrics['vehicles'], len(r.telemetry['t']))\n"
        "try:\n"
        "    import agents\n"
        "except ImportError:\n"
        "    print('no agents')\n"
    )
    env = dict(os.environ, PYTHONPATH=str(target))
    out = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split("\n")
    assert out[0].startswith(str(target / "refswarm"))
    assert out[1] == "4 124"  # 4 vehicles, a sample every 0.1 s over 3 s, 4 rows each
    assert out[2] == "no agents"
