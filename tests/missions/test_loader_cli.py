"""Mission files: validation errors name file, line and field; the command line."""

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from refswarm.missions.build import build
from refswarm.missions.cli import main
from refswarm.missions.loader import MissionError, parse, read_yaml
from refswarm.missions.rundir import LIBRARY, bundled

GOOD = """\
name: tiny
duration_s: 2
team:
  vehicles:
    - {id: 1}
    - {id: 2}
trajectories:
  path: {type: line, origin: [0, 0], velocity: [1, 0]}
tasks:
  - number: 1
    name: go
    actions:
      - {vehicles: all, trajectory: path}
criteria:
  min_separation_m: ">= 0.5"
"""


def _error(text):
    with pytest.raises(MissionError) as info:
        mission, lines = parse(text, "m.yaml")
        build(mission, lines, "m.yaml")
    return str(info.value)


def test_good_mission_parses_and_builds():
    mission, lines = parse(GOOD, "m.yaml")
    scn = build(mission, lines, "m.yaml")
    assert len(scn.vehicles) == 2 and scn.n_ticks == 200


@pytest.mark.parametrize(
    "old,new,line,field",
    [
        ("duration_s: 2", "duration_s: fast", 2, "duration_s"),
        ("    - {id: 2}", "    - {id: 2, kind: 7}", 6, "team.vehicles[1].kind"),
        ("    - {id: 2}", "    - {id: 2, colour: red}", 6, "team.vehicles[1].colour"),
        ("trajectory: path}", "trajectory: nowhere}", 13, "tasks[0].actions[0].trajectory"),
        ("    - {id: 2}", "    - {id: 1}", 6, "team.vehicles[1].id"),
        ("velocity: [1, 0]}", "velocity: [1]}", 8, "trajectories.path.velocity"),
        ("    - {id: 2}", "    - {id: 2, kind: hovercraft}", 6, "team.vehicles[1].kind"),
        ("name: go", "nom: go", 10, "tasks[0].name"),
    ],
)
def test_errors_name_file_line_and_field(old, new, line, field):
    assert old in GOOD
    msg = _error(GOOD.replace(old, new))
    assert msg.startswith(f"m.yaml:{line}: field {field}"), msg


def test_yaml_syntax_error_names_the_line():
    msg = _error(GOOD.replace("  vehicles:", "  vehicles: [", 1))
    assert msg.startswith("m.yaml:") and "YAML" in msg


def test_cli_bad_mission_exits_2_without_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(GOOD.replace("duration_s: 2", "duration_s: -1"))
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:2: field duration_s" in err and "Traceback" not in err
    assert main(["run", str(bad), "--quiet", "--out", str(tmp_path / "r")]) == 2
    assert main(["check", str(tmp_path / "missing.yaml")]) == 2
    crit = tmp_path / "crit.yaml"
    crit.write_text(GOOD.replace("min_separation_m:", "min_sepration_m:"))
    assert main(["check", str(crit)]) == 2
    assert ":15: field criteria.min_sepration_m" in capsys.readouterr().err


def test_every_bundled_mission_checks(capsys):
    names = [p.stem for p in bundled()]
    for base in (
        "formation-delay",
        "collision-one-group",
        "collision-two-groups",
        "target-detection",
    ):
        assert base in names and f"{base}-pointmass" in names
    assert "survey-long" in names
    for p in bundled():
        assert main(["check", str(p)]) == 0
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert all(n in out for n in names)


def test_schema_is_json_schema(capsys):
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["title"] == "Mission" and "team" in schema["properties"]
    # valid against the meta-schema it declares (Draft 2020-12 when it names none)
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    cls.check_schema(schema)
    # and it describes the files: every bundled mission validates (keys read as the loader
    # reads them: "on" stays a string), a wrongly typed field does not
    validator = cls(schema)
    for path in bundled():
        validator.validate(read_yaml(path.read_text())[0])
    doc = read_yaml((LIBRARY / "target-detection.yaml").read_text())[0]
    with pytest.raises(jsonschema.ValidationError, match="duration_s|long"):
        validator.validate({**doc, "duration_s": "long"})


def test_run_writes_the_run_directory(tmp_path):
    mission = tmp_path / "tiny.yaml"
    mission.write_text(GOOD)
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "refswarm",
            "run",
            str(mission),
            "--out",
            str(out),
            "--seed",
            "4",
        ],
        capture_output=True,
        text=True,
        cwd=Path(__file__).resolve().parents[2],
        env={"OPENBLAS_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"},
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    for f in ("score.json", "telemetry.csv", "decisions.json", "figure.png", "mission.yaml"):
        assert (out / f).exists()
    sc = json.loads((out / "score.json").read_text())
    assert sc["seed"] == 4 and sc["passed"] is True
    rows = (out / "telemetry.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 21  # header + 2 vehicles x 21 samples


def test_per_link_overrides():
    text = GOOD.replace(
        "criteria:",
        "link:\n  delay_s: 0.5\n  links:\n    - {from: [1], to: [2], delay_s: 5.0, loss: {model: gilbert, p_gb: 0.1}}\ncriteria:",
    )
    mission, lines = parse(text, "m.yaml")
    scn = build(mission, lines, "m.yaml")
    links = scn.transport.links
    assert links.link(1, 2).params.delay_s == 5.0 and links.link(1, 2).params.loss.kind == "gilbert"
    assert links.link(2, 1).params.delay_s == 0.5 and links.link(2, 1).params.loss.kind == "none"
    bad = text.replace("to: [2]", "to: [9]")
    with pytest.raises(MissionError, match=r"m.yaml:\d+: field link.links\[0\].to\[0\]"):
        m2, l2 = parse(bad, "m.yaml")
        build(m2, l2, "m.yaml")


def test_a_silent_mission_reports_0_bytes_without_a_saving_factor(tmp_path, capsys):
    mission = tmp_path / "tiny.yaml"
    mission.write_text(GOOD)
    code = main(["run", str(mission), "--transport", "inproc", "--quiet", "--out", str(tmp_path)])
    assert code == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert ", 0 B sent, real-time factor" in line and "baseline" not in line and "(x" not in line


def test_decisions_json_names_on_time_and_replayed_with_apply_times(tmp_path, capsys):
    text = GOOD.replace(
        "criteria:",
        "  - {number: 2, name: spread, actions: [{vehicles: all, beta: 2048, ramp_s: 1}]}\n"
        "rules:\n  - {at_s: 0.5, task: 2, issuer: 1}\n  - {at_s: 1.0, task: 2, issuer: 2, lead_s: 0.5}\n"
        "link: {delay_s: 0.3}\ncriteria:",
    )
    mission = tmp_path / "tiny.yaml"
    mission.write_text(text)
    assert main(
        ["run", str(mission), "--transport", "inproc", "--quiet", "--out", str(tmp_path)]
    ) in (0, 1)
    log = json.loads((tmp_path / "decisions.json").read_text())["decisions"]
    by_issuer = {d["issuer"]: d for d in log}
    late = by_issuer[1]["applied"]["2"]  # stamped 0.5 s, arrives 0.3 s later: replayed
    assert late["status"] == "replayed" and late["applied_s"] == late["received_s"] > 0.5
    early = by_issuer[2]["applied"]["1"]  # stamped 0.5 s ahead of a 0.3 s delay: on time
    assert early["status"] == "on time" and early["applied_s"] == 1.5 > early["received_s"]


def test_figure_legend_names_every_marker_and_the_axes():
    from refswarm.missions.plots import legend_handles

    labels = [h.get_label() for h in legend_handles(True, False, True, True, 1)]
    for name in ("start", "target", "detection radius", "desired position", "obstacles"):
        assert any(name in label for label in labels), name
    assert "x north points up, y east right (NED)" in labels
