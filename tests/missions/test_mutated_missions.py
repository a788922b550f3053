"""Property: any mutation of a bundled mission file gets an answer, never an internal error.

Hypothesis mutates the bundled missions (a value's type; a number made NaN, inf, huge, tiny,
negative; a list's length; the file's encoding; deep nesting; YAML aliases; a field removed
or added) and runs ``refswarm check`` and ``refswarm run --duration 1`` in-process on the
in-process transport.  Both must exit 0, 1 or 2 (never 3), with no traceback, and agree on
whether the file is valid (exit 2 from both, or from neither).  A mutated file is read in
bounded memory, and no call hangs (the old loader took minutes and gigabytes on an alias
bomb); the bound is generous so that a loaded machine does not break it.
"""

from __future__ import annotations

import math
import time
import tracemalloc
from pathlib import Path

import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from refswarm.missions.cli import main
from refswarm.missions.rundir import LIBRARY

BASES = ["target-detection", "collision-one-group-pointmass", "formation-delay"]
DATA = {name: yaml.safe_load((LIBRARY / f"{name}.yaml").read_text()) for name in BASES}
HANG_S = 60.0  # a hang detector, not a speed limit: the old code hung for minutes
CHECK_PEAK_BYTES = 64e6
SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-300, 0, -1, 2**70, 7.5]
OTHER_TYPES = ["x", "", [], {}, None, True, [1, 2, 3], {"a": 1}]
HOLE = "__refswarm_hole__"


def _paths(node, path=()):
    yield path
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, path + (k,))
    elif isinstance(node, list):
        for j, v in enumerate(node):
            yield from _paths(v, path + (j,))


def _get(node, path):
    for p in path:
        node = node[p]
    return node


def _set(node, path, value):
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


@st.composite
def mutated(draw) -> bytes:
    import copy

    base = draw(st.sampled_from(BASES))
    data = copy.deepcopy(DATA[base])
    paths = [p for p in _paths(data) if p]
    path = draw(st.sampled_from(paths))
    value = _get(data, path)
    kind = draw(
        st.sampled_from(
            ["type", "number", "length", "encoding", "nesting", "alias", "bomb", "drop", "extra"]
        )
    )
    text_hole = None
    if kind == "type":
        _set(data, path, draw(st.sampled_from(OTHER_TYPES)))
    elif kind == "number":
        nums = [p for p in paths if isinstance(_get(data, p), (int, float))]
        if nums:
            path = draw(st.sampled_from(nums))
        _set(data, path, draw(st.sampled_from(SPECIAL)))
    elif kind == "length":
        lists = [p for p in paths if isinstance(_get(data, p), list)]
        path = draw(st.sampled_from(lists))
        items = _get(data, path)
        n = draw(st.sampled_from([0, 1, 3, 300, 20_000]))
        _set(data, path, (items * (n // max(len(items), 1) + 1))[:n])
    elif kind == "nesting":
        depth = draw(st.sampled_from([30, 1000, 10_000]))
        text_hole = "[" * depth + "1" + "]" * depth
    elif kind == "alias":
        text_hole = "*shared"
    elif kind == "bomb":
        text_hole = "*l9"
    elif kind == "drop" and isinstance(path[-1], str):
        _get(data, path[:-1]).pop(path[-1])
    elif kind == "extra" and isinstance(value, dict):
        value["surprise"] = 1
    if text_hole is not None:
        _set(data, path, HOLE)
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=10_000)
    if text_hole is not None:
        prefix = "shared: &shared [1, 2]\n" if kind == "alias" else ""
        if kind == "bomb":
            prefix = 'l0: &l0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + "".join(
                f"l{j}: &l{j} [" + ",".join([f"*l{j - 1}"] * 9) + "]\n" for j in range(1, 10)
            )
        text = prefix + text.replace(HOLE, text_hole).replace(f"'{text_hole}'", text_hole)
    raw = text.encode()
    if kind == "encoding":
        how = draw(st.sampled_from(["utf-16", "latin-1", "nul", "garbage", "utf-8-bom"]))
        if how == "utf-16":
            raw = text.encode("utf-16")
        elif how == "latin-1":
            raw = text.replace("a", "\xe9", 1).encode("latin-1")
        elif how == "nul":
            raw = raw[: len(raw) // 2] + b"\0" + raw[len(raw) // 2 :]
        elif how == "garbage":
            raw = draw(st.binary(min_size=1, max_size=200))
        else:
            raw = b"\xef\xbb\xbf" + raw
    return raw


def _call(capsys, *args: str) -> tuple[int, str]:
    t0 = time.perf_counter()
    code = main(list(args))
    wall = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert wall < HANG_S, f"{args[0]} took {wall:.0f} s"
    assert code in (0, 1, 2), err
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err
    return code, err


@settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(raw=mutated())
def test_mutated_missions_get_an_answer_from_check_and_run_alike(raw, capsys, tmp_path_factory):
    d = tmp_path_factory.mktemp("mut")
    path = Path(d) / "m.yaml"
    path.write_bytes(raw)
    tracemalloc.start()
    try:
        check, check_err = _call(capsys, "check", str(path))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < CHECK_PEAK_BYTES
    out = Path(d) / "run"
    args = ["run", str(path), "--transport", "inproc", "--quiet", "--duration", "1"]
    run, run_err = _call(capsys, *args, "--out", str(out))
    event(f"check exit {check}, run exit {run}")
    assert (check == 2) == (run == 2), (check_err, run_err)
    if check == 2:
        assert check_err.startswith(f"refswarm: {path}")
        assert check_err == run_err  # the same line, from the same checks
