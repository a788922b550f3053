"""``refswarm schema``: a valid JSON Schema that documents itself (issue 17, item 5)."""

import json

import jsonschema
import pytest

from refswarm.missions.cli import main
from refswarm.missions.loader import MissionError, parse, read_yaml
from refswarm.missions.rundir import bundled
from refswarm.missions.scoring import EXTRA_KEYS, METRIC_KEYS


@pytest.fixture(scope="module")
def schema():
    return _schema()


def _schema():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["schema"]) == 0
    return json.loads(buf.getvalue())


def test_schema_is_valid_against_the_meta_schema(schema):
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(schema)


def test_schema_states_the_file_limits(schema):
    assert "at most 1024 KiB of UTF-8" in schema["description"]
    assert "no aliases" in schema["description"] and "finite" in schema["description"]


def test_every_bundled_mission_validates_against_the_schema(schema):
    validator = jsonschema.Draft202012Validator(schema)
    for p in bundled():
        errors = list(validator.iter_errors(read_yaml(p.read_text())[0]))  # YAML 1.1: on != True
        assert not errors, (p.name, errors[0].message)
    bad = read_yaml(bundled()[0].read_text())[0]
    bad["criteria"] = {"happiness": ">= 1"}
    assert not validator.is_valid(bad)


def test_criteria_name_every_metric_with_its_unit_and_the_syntax(schema):
    crit = schema["properties"]["criteria"]
    assert set(crit["propertyNames"]["enum"]) == set(METRIC_KEYS + EXTRA_KEYS)
    for name, prop in crit["properties"].items():
        unit = prop["description"].split("]")[0].lstrip("[")
        assert unit and len(prop["description"]) > len(unit) + 5, name
    assert crit["properties"]["min_separation_m"]["description"].startswith("[m]")
    assert crit["properties"]["comm_bytes"]["description"].startswith("[B]")
    assert "'A..B'" in crit["description"] and "'>= X'" in crit["description"]


def test_vehicle_kinds_list_their_options(schema):
    kind = schema["$defs"]["TeamSpec"]["properties"]["kind"]
    assert kind["enum"] == ["auv", "ideal", "pointmass", "quadrotor"]
    assert "pointmass: Ku=20.0" in kind["description"] and "mass=2.0" in kind["description"]
    assert "ideal: none" in kind["description"]


def test_trajectories_are_a_discriminated_union_with_their_fields(schema):
    traj = schema["properties"]["trajectories"]["additionalProperties"]
    mapping = traj["discriminator"]["mapping"]
    assert sorted(mapping) == ["circle", "hold", "lawnmower", "line", "sinusoid", "waypoints"]
    required = {
        name: set(schema["$defs"][ref.split("/")[-1]]["required"]) for name, ref in mapping.items()
    }
    assert required["line"] == {"type", "origin", "velocity"}
    assert required["circle"] == {"type", "center", "radius", "period"}
    assert required["lawnmower"] == {
        "type",
        "origin",
        "leg_length",
        "lane_spacing",
        "speed",
        "legs",
    }
    assert "period" not in schema["$defs"]["LineTrajectory"]["properties"]


def test_id_range_spacing_and_ranges_are_stated(schema):
    vid = schema["$defs"]["VehicleSpec"]["properties"]["id"]
    assert (vid["minimum"], vid["maximum"]) == (1, 255)
    beta = schema["$defs"]["ReferenceSpec"]["properties"]["beta"]
    assert "(beta/|alpha|)^(1/6)" in beta["description"]
    dt = schema["properties"]["dt_ref"]
    assert dt["minimum"] == 1e-4 and dt["maximum"] == 1.0
    assert schema["properties"]["obstacles"]["maxItems"] == 1000


def test_a_trajectory_missing_a_field_names_the_field_not_the_tag():
    text = """\
name: t
duration_s: 2
team: {vehicles: [{id: 1}]}
trajectories:
  path: {type: circle, center: [0, 0], period: 10}
tasks: [{number: 1, name: go, actions: [{vehicles: all, trajectory: path}]}]
"""
    with pytest.raises(MissionError, match=r"^m.yaml:5: field trajectories.path.radius: Field req"):
        parse(text, "m.yaml")
    with pytest.raises(MissionError, match=r"^m.yaml:5: field trajectories.path.type: Input tag"):
        parse(text.replace("type: circle", "type: spiral"), "m.yaml")
    inline = text.replace("trajectory: path", "trajectory: {type: hold}")
    inline = inline.replace("period: 10", "period: 10, radius: 5")
    with pytest.raises(
        MissionError, match=r"^m.yaml:6: field tasks\[0\].actions\[0\].trajectory.point"
    ):
        parse(inline, "m.yaml")
