"""Every bad input gets exit code 2 and one line naming file, line and field (issue 17).

One named test per row of the issue's table; each calls the command line in-process
(``refswarm.missions.cli.main``) with the in-process transport, so that the whole file runs in
a few seconds.  A mission that is valid but fails at run time exits 1 with the reason in
score.json.
"""

from __future__ import annotations

import json
import os
import stat
import tracemalloc
from pathlib import Path

import pytest

from refswarm.missions.cli import main

MAX_BYTES = 1 << 20  # refswarm.missions.loader.MAX_BYTES

TINY = """\
name: tiny
duration_s: 2
team:
  kind: ideal
  vehicles:
    - {id: 1, role: master, position: [0, 0]}
    - {id: 2, position: [0, 2]}
    - {id: 3, position: [2, 0]}
    - {id: 4, position: [2, 2]}
obstacles: [[10, 10]]
targets:
  - {position: [8, -27], investigators: 2}
link: {delay_s: 0.5}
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


def _write(tmp_path: Path, text: str | bytes, name: str = "m.yaml") -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return p


def _cli(capsys, *args: str) -> tuple[int, str]:
    code = main(list(args))
    err = capsys.readouterr().err
    return code, err


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and "site-packages" not in err
    return lines[0]


def _both(capsys, tmp_path: Path, text, *run_flags: str) -> tuple[str, str]:
    """check and run of the same bad file: both exit 2 with one line; returns the two lines."""
    p = _write(tmp_path, text)
    code, err = _cli(capsys, "check", str(p))
    assert code == 2, err
    check_line = _one_line(err)
    out = tmp_path / "run"
    code, err = _cli(
        capsys, "run", str(p), "--transport", "inproc", "--quiet", "--out", str(out), *run_flags
    )
    assert code == 2, err
    assert not (out / "score.json").exists()  # refused before anything ran
    return check_line, _one_line(err)


def _mutate(old: str, new: str) -> str:
    assert old in TINY, old
    return TINY.replace(old, new, 1)


def test_tiny_mission_is_valid(capsys, tmp_path):
    code, err = _cli(capsys, "check", str(_write(tmp_path, TINY)))
    assert code == 0, err


# ---- row 1: alias bombs, huge files


def test_alias_bomb_is_refused_at_its_line_in_bounded_memory(capsys, tmp_path):
    bomb = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
    for j in range(1, 9):
        prev = chr(ord("a") + j - 1)
        bomb += f"{chr(ord('a') + j)}: &{chr(ord('a') + j)} [" + ",".join([f"*{prev}"] * 9) + "]\n"
    tracemalloc.start()
    try:
        check, run = _both(capsys, tmp_path, bomb + TINY)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert check == f"refswarm: {tmp_path / 'm.yaml'}:2: YAML aliases (*a) are not allowed"
    assert run == check
    assert peak < 20e6  # the old loader expanded 9^9 strings (2.3-4.8 GB)


def test_alias_inside_obstacles_is_refused(capsys, tmp_path):
    text = "i: &i [[1, 1], [2, 2]]\n" + TINY.replace("obstacles: [[10, 10]]", "obstacles: *i")
    check, _ = _both(capsys, tmp_path, text)
    assert ":11: YAML aliases (*i) are not allowed" in check


def test_file_over_the_size_limit_is_refused_without_reading_it(capsys, tmp_path):
    obstacles = "obstacles:\n" + "  - [1, 1]\n" * (2 * MAX_BYTES // 11)
    check, _ = _both(capsys, tmp_path, TINY.replace("obstacles: [[10, 10]]\n", "") + obstacles)
    assert check.endswith("the file is larger than 1024 KiB (the limit of a mission file)")


def test_too_many_obstacles_within_the_size_limit(capsys, tmp_path):
    many = "obstacles: [" + ", ".join(["[1, 1]"] * 1500) + "]"
    check, _ = _both(capsys, tmp_path, TINY.replace("obstacles: [[10, 10]]", many))
    assert ":10: field obstacles: List should have at most 1000 items" in check


def test_a_list_longer_than_the_reader_limit_stops_the_reading(capsys, tmp_path):
    many = "obstacles: [" + ",".join(["0"] * 20_000) + "]"
    check, _ = _both(capsys, tmp_path, TINY.replace("obstacles: [[10, 10]]", many))
    assert ":10: field obstacles: more than 2000 items" in check


def test_too_many_values_in_all_stop_the_reading(capsys, tmp_path):
    points = "[" + "[0, 0]," * 1999 + "[1, 1]]"
    many = "".join(f"  w{j}: {{type: waypoints, speed: 1, points: {points}}}\n" for j in range(9))
    text = TINY.replace("trajectories:\n", "trajectories:\n" + many)
    check, _ = _both(capsys, tmp_path, text)
    assert "more than 20000 values in the file" in check


# ---- row 2: encodings


@pytest.mark.parametrize(
    "raw,message",
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", ":3: not a text file (NUL byte at offset 8)"),
        (TINY.encode().replace(b"go", b"g\xe9", 1), ":18: not UTF-8 (byte 0xe9 at offset"),
        (
            b"\xff\xfe" + TINY.encode("utf-16-le"),
            ":1: the file is UTF-16-encoded; save it as UTF-8",
        ),
        (TINY.encode().replace(b"tiny", b"ti\x07ny"), ":1: unprintable character U+0007"),
    ],
    ids=["binary", "latin-1", "utf-16-bom", "control-character"],
)
def test_undecodable_files_exit_2_with_their_line(capsys, tmp_path, raw, message):
    check, _ = _both(capsys, tmp_path, raw)
    assert message in check


def test_utf8_bom_is_accepted(capsys, tmp_path):
    code, err = _cli(capsys, "check", str(_write(tmp_path, b"\xef\xbb\xbf" + TINY.encode())))
    assert code == 0, err


# ---- row 3: nesting


@pytest.mark.parametrize(
    "old,new,line",
    [
        ("name: tiny", "name: " + "[" * 10_000 + "]" * 10_000, 1),
        ('min_separation_m: ">= 0.5"', "deep: " + "{a: " * 10_000 + "1" + "}" * 10_000, 22),
        (
            "obstacles: [[10, 10]]",
            "obstacles:\n" + "".join("  " * i + "-\n" for i in range(60)),
            34,
        ),
    ],
    ids=["deep-flow-list", "deep-map-in-criteria", "deep-block-list"],
)
def test_deep_nesting_exits_2(capsys, tmp_path, old, new, line):
    check, _ = _both(capsys, tmp_path, _mutate(old, new))
    assert f"m.yaml:{line}:" in check and ("nest" in check), check


# ---- rows 4-5: time step and duration


@pytest.mark.parametrize(
    "old,new,expect",
    [
        ("duration_s: 2", "duration_s: 2\ndt_ref: 1e-300", ":3: field dt_ref: Input should be"),
        ("duration_s: 2", "duration_s: .inf", ":2: field duration_s: Input should be a finite"),
        ("duration_s: 2", "duration_s: 1e308", ":2: field duration_s: Input should be less"),
        ("duration_s: 2", "duration_s: 2\ndt_ref: 100", ":3: field dt_ref: Input should be less"),
        (
            "duration_s: 2",
            "duration_s: 0.5\ndt_ref: 0.8",
            ":3: field dt_ref: dt_ref 0.8 s is longer",
        ),
    ],
)
def test_time_step_and_duration_in_range_and_consistent(capsys, tmp_path, old, new, expect):
    check, run = _both(capsys, tmp_path, _mutate(old, new))
    assert expect in check and expect in run


def test_an_inconsistent_file_stays_invalid_with_a_duration_flag(capsys, tmp_path):
    text = _mutate("duration_s: 2", "duration_s: 0.5\ndt_ref: 0.8")
    check, run = _both(capsys, tmp_path, text, "--duration", "1")
    assert ":3: field dt_ref: dt_ref 0.8 s is longer than duration_s (0.5 s)" in check
    assert run == check


@pytest.mark.parametrize(
    "value,expect",
    [
        ("inf", "argument --duration: inf is not in (0, 100000] s"),
        ("0", "argument --duration: 0 is not in (0, 100000] s"),
        ("0.001", "--duration 0.001: shorter than one reference step (dt_ref = 0.01 s"),
        ("nan", "argument --duration: nan is not in"),
    ],
)
def test_duration_flag_is_validated_and_blamed(capsys, tmp_path, value, expect):
    p = _write(tmp_path, TINY)
    code, err = _cli(capsys, "run", str(p), "--transport", "inproc", "--quiet", "--duration", value)
    assert code == 2
    assert expect in _one_line(err) and "m.yaml:" not in err.split("(")[0]


# ---- row 6: NaN and inf anywhere


@pytest.mark.parametrize(
    "old,new,line,field",
    [
        (
            "{id: 2, position: [0, 2]}",
            "{id: 2, position: [.nan, 2]}",
            7,
            "team.vehicles[1].position[0]",
        ),
        ("obstacles: [[10, 10]]", "obstacles: [[10, .inf]]", 10, "obstacles[0][1]"),
        ("duration_s: 2", "duration_s: 2\nreference: {alpha: .nan}", 3, "reference.alpha"),
        ("duration_s: 2", "duration_s: 2\nreference: {beta: -.inf}", 3, "reference.beta"),
        ("velocity: [1, 0]}", "velocity: [.nan, 0]}", 15, "trajectories.path.velocity[0]"),
        ("delay_s: 0.5", "delay_s: .inf", 13, "link.delay_s"),
    ],
)
def test_nan_and_inf_are_refused_at_their_field(capsys, tmp_path, old, new, line, field):
    check, run = _both(capsys, tmp_path, _mutate(old, new))
    assert f"m.yaml:{line}: field {field}: Input should be a finite number" in check, check
    assert run == check


# ---- row 7: vehicles inside obstacles or on top of each other


def test_vehicle_starting_inside_an_obstacle(capsys, tmp_path):
    text = _mutate("team:\n  kind: ideal", "team:\n  kind: pointmass").replace(
        "obstacles: [[10, 10]]", "obstacles: [[10, 10], [2.1, 2.0]]"
    )
    check, _ = _both(capsys, tmp_path, text)
    assert (
        "m.yaml:9: field team.vehicles[3].position: vehicle 4 starts 0.1 m from obstacle 1" in check
    )


def test_vehicles_on_top_of_each_other(capsys, tmp_path):
    text = _mutate("{id: 3, position: [2, 0]}", "{id: 3, position: [0, 2]}")
    check, _ = _both(capsys, tmp_path, text)
    assert "m.yaml:8: field team.vehicles[2].position: vehicle 3 starts 0 m from vehicle 2" in check


def test_random_start_inside_an_obstacle(capsys, tmp_path):
    text = TINY.replace(", position: [0, 2]", "").replace(
        "obstacles: [[10, 10]]", "obstacles: [[0, 0.1]]"
    )
    text = text.replace(
        "{id: 1, role: master, position: [0, 0]}", "{id: 1, role: master, position: [5, 5]}"
    )
    text = text.replace("team:\n", "team:\n  initial: {spread_radius: 0}\n")
    check, _ = _both(capsys, tmp_path, text)
    assert "field team.initial: vehicle 2's random start is 0.1 m from obstacle 0" in check


# ---- row 8: criteria


@pytest.mark.parametrize(
    "old,new,expect",
    [
        ('">= 0.5"', '"big enough"', "field criteria.min_separation_m: bad criterion 'big enough'"),
        ("min_separation_m:", "happiness:", "field criteria.happiness: unknown metric 'happiness'"),
        ("min_separation_m:", "min_sepration_m:", "did you mean min_separation_m"),
        ('">= 0.5"', '">= e"', "'e' is not a finite number"),
        ('">= 0.5"', '"3..1"', "the range is empty"),
    ],
)
def test_criteria_are_checked_by_check_and_run_before_running(capsys, tmp_path, old, new, expect):
    check, run = _both(capsys, tmp_path, _mutate(old, new))
    assert ":22: " + expect.split(":")[0] in check or expect in check
    assert expect in check and run == check


# ---- rows 9-10: the reported line is the offending value's


def test_unknown_team_kind_is_reported_at_its_own_line(capsys, tmp_path):
    check, _ = _both(capsys, tmp_path, _mutate("kind: ideal", "kind: submarine"))
    assert "m.yaml:4: field team.kind: unknown vehicle kind 'submarine'" in check


def test_nan_line_velocity_is_reported_at_the_velocity(capsys, tmp_path):
    text = TINY.replace(", position: [0, 2]", "").replace("velocity: [1, 0]", "velocity: [1, .nan]")
    check, _ = _both(capsys, tmp_path, text)
    assert "m.yaml:15: field trajectories.path.velocity[1]: Input should be a finite" in check


def test_a_bad_value_in_a_block_mapping_is_reported_at_its_line(capsys, tmp_path):
    text = _mutate("    name: go", "    name: go\n    once_per_ref: maybe")
    check, _ = _both(capsys, tmp_path, text)
    assert "m.yaml:19: field tasks[0].once_per_ref: Input should be a valid boolean" in check


# ---- row 11: the name is not a path


@pytest.mark.parametrize("name", ["../../../somewhere/evil", '""', "a/b", ".hidden", "x" * 65])
def test_mission_name_is_a_slug(capsys, tmp_path, name):
    check, _ = _both(capsys, tmp_path, _mutate("name: tiny", f"name: {name}"))
    assert "m.yaml:1: field name: " in check and "not a slug" in check


def test_default_run_directory_stays_in_runs(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = _write(tmp_path, TINY)
    code, err = _cli(capsys, "run", str(p), "--transport", "inproc", "--quiet", "--duration", "0.1")
    assert code == 0, err
    assert [d.name for d in (tmp_path / "runs").iterdir()] == ["tiny-s0"]


# ---- row 12: silently accepted before


@pytest.mark.parametrize(
    "old,new,expect",
    [
        (
            "duration_s: 2",
            "duration_s: 2\nduration_s: 3",
            "m.yaml:3: field duration_s: duplicate key",
        ),
        (
            "{id: 4, position: [2, 2]}",
            "{id: 4, position: [2, 2], id: 5}",
            "m.yaml:9: field team.vehicles[3].id: duplicate key",
        ),
        (
            "velocity: [1, 0]}",
            "velocity: [1, 0, 0]}",
            "m.yaml:15: field trajectories.path.velocity: 3 numbers in a 2-D mission",
        ),
        (
            "duration_s: 2",
            "duration_s: 2\ndim: 3",
            "m.yaml:7: field team.vehicles[0].position: 2 numbers in a 3-D mission",
        ),
        (
            "link: {delay_s: 0.5}",
            "link: {delay_s: 5}\nhistory_s: 4",
            "m.yaml:14: field history_s: history_s 4 s must exceed the worst link delay",
        ),
        (
            "{id: 2, position: [0, 2]}",
            "{id: 2, role: master, position: [0, 2]}",
            "m.yaml:7: field team.vehicles[1].role: a second master",
        ),
        (
            "investigators: 2",
            "investigators: 9",
            "m.yaml:12: field targets[0].investigators: 9 investigators in a team of 4",
        ),
        (
            "{id: 3, position: [2, 0]}",
            "{id: 2, position: [2, 0]}",
            "m.yaml:8: field team.vehicles[2].id: duplicate vehicle id 2",
        ),
    ],
    ids=[
        "duplicate-key",
        "duplicate-key-flow",
        "3-vector-in-2d",
        "2-vector-in-3d",
        "history",
        "two-masters",
        "investigators",
        "duplicate-id",
    ],
)
def test_rules_that_were_silently_accepted(capsys, tmp_path, old, new, expect):
    check, run = _both(capsys, tmp_path, _mutate(old, new))
    assert expect in check and run == check


def test_delay_flag_longer_than_the_history_is_blamed_on_the_flag(capsys, tmp_path):
    p = _write(tmp_path, TINY)
    code, err = _cli(capsys, "run", str(p), "--transport", "inproc", "--quiet", "--delay", "40")
    assert code == 2
    assert (
        _one_line(err).startswith("refswarm run: history_s 30 s must exceed")
        and "(with --delay" in err
    )


# ---- row 13: --out checked before the run


def test_out_that_cannot_be_used_fails_before_the_simulation(capsys, tmp_path):
    p = _write(tmp_path, TINY.replace("duration_s: 2", "duration_s: 10000\ndt_ref: 0.001"))
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    cases = [
        ("/dev/null", "exists and is not a directory"),
        (str(a_file / "sub"), "a parent of it is a file"),
    ]
    for out, expect in cases:
        # a ten-million-step mission: were it simulated first, this test would not finish
        code, err = _cli(capsys, "run", str(p), "--transport", "inproc", "--quiet", "--out", out)
        assert code == 2 and _one_line(err).startswith(f"refswarm run: --out {out}: {expect}")


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write in a read-only directory")
def test_read_only_out_fails_before_the_simulation(capsys, tmp_path):
    p = _write(tmp_path, TINY.replace("duration_s: 2", "duration_s: 10000\ndt_ref: 0.001"))
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    code, err = _cli(capsys, "run", str(p), "--transport", "inproc", "--quiet", "--out", str(ro))
    assert code == 2 and "cannot write in it" in _one_line(err)


# ---- rows 14-16: command-line values


@pytest.mark.parametrize(
    "args,expect",
    [
        (
            ["--zenoh-connect", "notanendpoint"],
            "argument --zenoh-connect: 'notanendpoint' is not a Zenoh endpoint PROTOCOL/HOST:PORT",
        ),
        (["--zenoh-connect", "http/h:7447"], "unknown protocol 'http'"),
        (["--zenoh-connect", "tcp/h:99999"], "port 99999 out of range"),
        (["--seed", "abc"], "argument --seed: expected an integer, got 'abc'"),
        (["--seed", "-5"], "argument --seed: -5 is not in [0, 9223372036854775807]"),
        (["--transport", "bogus"], "argument --transport: invalid choice: 'bogus'"),
        (["--bogus"], "unrecognized arguments: --bogus"),
        (["--delay", "-1"], "argument --delay: -1 is not in [0, 60] s"),
        (["--jitter", "inf"], "argument --jitter: inf is not in [0, 60] s"),
        (["--loss", "nan"], "loss probability must be in [0, 1], got nan"),
        (["--external", "0,3"], "--external takes vehicle ids 1..255"),
    ],
)
def test_bad_flags_give_one_line(capsys, tmp_path, args, expect):
    p = _write(tmp_path, TINY)
    code, err = _cli(capsys, "run", str(p), *args)
    assert code == 2
    line = _one_line(err)
    assert expect in line and "m.yaml" not in line
    assert "/rustc/" not in err and ".rs:" not in err
    if "argument" in expect or "unrecognized" in expect:
        assert line.startswith("refswarm run: ") and line.endswith("see `refswarm run --help`")


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == "refswarm 0.1.0"


def test_vehicle_help_describes_every_flag(capsys):
    import re

    assert main(["vehicle", "--help"]) == 0
    out = capsys.readouterr().out
    blocks: list[list[str]] = []
    for ln in out.split("options:")[1].splitlines():
        if re.match(r"^  -", ln):
            blocks.append([ln.strip()])
        elif blocks and ln.startswith("    "):
            blocks[-1].append(ln.strip())
    assert len(blocks) >= 12
    for block in blocks:  # the flag, then its description (same line or the next ones)
        text = " ".join(block)
        described = re.split(r"\s{2,}", block[0], maxsplit=1)[1:] or block[1:]
        assert described, f"no description: {text}"


# ---- row 17: REFSWARM_DEBUG keeps the exit code


def test_debug_keeps_the_exit_code_and_adds_the_traceback(capsys, tmp_path, monkeypatch):
    import refswarm.missions.rundir as rundir

    def broken(*a, **k):
        raise KeyError("a bug")

    monkeypatch.setattr(rundir, "simulate", broken)
    p = str(_write(tmp_path, TINY))
    code, err = _cli(capsys, "run", p, "--transport", "inproc", "--quiet")
    assert code == 3 and _one_line(err) == "refswarm: internal error: KeyError: 'a bug'"
    monkeypatch.setenv("REFSWARM_DEBUG", "1")
    code, err = _cli(capsys, "run", p, "--transport", "inproc", "--quiet")
    assert code == 3 and "Traceback" in err and "KeyError: 'a bug'" in err


# ---- what-to-build 4: runtime failures from the mission


@pytest.mark.parametrize(
    "options,reason",
    [
        ("{gamma: 1.0e9}", "ThetaRSingular: Theta_r is singular"),
        ("{true_drag_linear: -50}", "ThetaRSingular: Theta_r is singular"),
    ],
    ids=["singular-design", "diverging-plant"],
)
def test_runtime_failure_exits_1_with_the_vehicle_in_score_json(
    capsys, tmp_path, monkeypatch, options, reason
):
    text = _mutate("team:\n  kind: ideal", f"team:\n  kind: pointmass\n  options: {options}")
    p = _write(tmp_path, text)
    out = tmp_path / "run"
    code, err = _cli(capsys, "run", str(p), "--transport", "inproc", "--quiet", "--out", str(out))
    assert code == 1
    line = _one_line(err)
    sc = json.loads((out / "score.json").read_text())
    f = sc["failure"]
    assert line.startswith(f"tiny (seed 0): FAILED at t = {f['t_s']:g} s: vehicle {f['vehicle']}: ")
    assert sc["passed"] is False and f["vehicle"] in (1, 2, 3, 4) and f["reason"].startswith(reason)
    assert reason in line
    monkeypatch.setenv("REFSWARM_DEBUG", "1")
    code, err = _cli(capsys, "run", str(p), "--transport", "inproc", "--quiet", "--out", str(out))
    assert code == 1


# ---- row 18: a team too large for real time


def test_check_warns_about_a_team_too_large_for_real_time(capsys, tmp_path):
    vehicles = "".join(f"    - {{id: {i}, position: [{i}, 0]}}\n" for i in range(1, 256))
    text = (
        TINY.split("  vehicles:\n")[0]
        + "  vehicles:\n"
        + vehicles
        + TINY.split("{id: 4, position: [2, 2]}\n")[1]
    )
    p = _write(tmp_path, text)
    assert main(["check", str(p)]) == 0
    out = capsys.readouterr().out
    assert "warning: a team of 255 vehicles needs about" in out and "cannot run in real time" in out


def test_check_prints_the_spacing_and_warns_about_a_long_sweep(capsys, tmp_path):
    text = _mutate(
        "velocity: [1, 0]}",
        "velocity: [1, 0]}\n  sweep: {type: lawnmower, origin: [0, 0], leg_length: 50, lane_spacing: 5, speed: 1, legs: 4}",
    ).replace("duration_s: 2", "duration_s: 2\nreference: {alpha: -0.5, beta: 32}")
    assert main(["check", str(_write(tmp_path, text))]) == 0
    out = capsys.readouterr().out
    assert "reference spacing (beta/|alpha|)^(1/6) = 2 m" in out
    assert (
        "warning: trajectories.sweep: the lawnmower sweep takes 215 s, longer than the duration (2 s)"
        in out
    )


def test_runtime_failure_in_vehicle_processes_exits_1_with_the_reason(capsys, tmp_path):
    """Over Zenoh, one process per vehicle: the failing process's reason reaches score.json."""
    text = _mutate("team:\n  kind: ideal", "team:\n  kind: pointmass\n  options: {gamma: 1.0e9}")
    text = text.replace("    - {id: 3, position: [2, 0]}\n    - {id: 4, position: [2, 2]}\n", "")
    p = _write(tmp_path, text.replace("duration_s: 2", "duration_s: 0.5"))  # two processes
    out = tmp_path / "run"
    code, err = _cli(capsys, "run", str(p), "--transport", "zenoh", "--quiet", "--out", str(out))
    assert code == 1, err
    sc = json.loads((out / "score.json").read_text())
    f = sc["failure"]
    assert sc["passed"] is False and f["reason"].startswith("ThetaRSingular: Theta_r is singular")
    assert f["vehicle"] in sc["transport"]["vehicles_crashed"] and f["tick"] == round(
        f["t_s"] / 0.01
    )
    assert _one_line(err).startswith(f"tiny (seed 0): FAILED at t = {f['t_s']:g} s: vehicle ")


def test_a_diverging_state_stops_the_run_with_the_vehicle_named(monkeypatch):
    import numpy as np

    from refswarm.missions.build import VehicleFailure, build
    from refswarm.missions.loader import parse
    from refswarm.missions.runner import run

    mission, lines = parse(TINY, "m.yaml")
    scn = build(mission, lines, "m.yaml")
    mover = scn.vehicles[2].mover
    real, calls = mover.position, [0]

    def position():  # the plant's state turns NaN after 20 calls (a few ticks)
        calls[0] += 1
        return real() * (np.nan if calls[0] > 20 else 1.0)

    monkeypatch.setattr(mover, "position", position)
    with pytest.raises(VehicleFailure) as info:
        run(scn)
    assert info.value.vehicle == 3 and info.value.reason.startswith("its state diverged")
    assert 0 < info.value.t_s < 0.2
    # a failure crosses a process boundary whole (a sweep's or a benchmark's worker): it
    # once unpickled without its fields, which killed a multiprocessing pool's result thread
    import pickle

    back = pickle.loads(pickle.dumps(info.value))
    assert (back.vehicle, back.tick, back.t_s, back.reason, str(back)) == (
        3,
        info.value.tick,
        info.value.t_s,
        info.value.reason,
        str(info.value),
    )


@pytest.mark.parametrize(
    ("new", "expect"),
    [
        (
            "link: {delay_s: 0.5, outages: [{vehicle: 9, from_s: 1, to_s: 2}]}",
            "m.yaml:13: field link.outages[0].vehicle: no vehicle with id 9",
        ),
        (
            "link: {delay_s: 0.5, outages: [{vehicle: 2, from_s: 1, to_s: 1}]}",
            "m.yaml:13: field link.outages[0].to_s: to_s must be after from_s",
        ),
    ],
    ids=["outage-vehicle", "outage-window"],
)
def test_an_outage_of_no_vehicle_or_no_time_is_refused(capsys, tmp_path, new, expect):
    check, run = _both(capsys, tmp_path, _mutate("link: {delay_s: 0.5}", new))
    assert expect in check and run == check
