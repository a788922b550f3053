"""The Chapter 3 reproductions: files, columns, and the tracking criteria recomputed from CSV."""

import csv
import json

import numpy as np
import pytest

from refswarm.missions.reproduce import ch3
from refswarm.missions.reproduce.registry import CHAPTER_MODULES

EXAMPLE_COLUMNS = ["t", "phi", "theta", "psi", "z", "phi_r", "theta_r", "psi_r", "z_r"] + [
    "phi_d",
    "theta_d",
    "psi_d",
    "z_d",
    "p2_1",
    "p2_2",
    "p2_3",
    "p2_4",
]
POSITION_COLUMNS = ["t", "x", "y", "z", "x_d", "y_d", "z_d", "phi", "theta", "psi"] + [
    f"p2_{i}" for i in range(1, 5)
]


def _read(path):
    with open(path, encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    data = np.array([[float(c) for c in r] for r in rows[1:]])
    return header, {name: data[:, i] for i, name in enumerate(header)}


def _run(name, tmp_path_factory):
    out = tmp_path_factory.mktemp(name)
    metrics = ch3.EXAMPLES[name].run(out)
    for f in ("figure.png", "trajectory.csv", "metrics.json"):
        assert (out / f).stat().st_size > 0
    assert json.loads((out / "metrics.json").read_text())["passed"] is True
    return out, metrics


@pytest.fixture(scope="module")
def known(tmp_path_factory):
    return _run("ch3-quadrotor-known", tmp_path_factory)


@pytest.fixture(scope="module")
def adaptive(tmp_path_factory):
    return _run("ch3-quadrotor", tmp_path_factory)


@pytest.fixture(scope="module")
def position(tmp_path_factory):
    return _run("ch3-quadrotor-position", tmp_path_factory)


def test_registered():
    assert "refswarm.missions.reproduce.ch3" in CHAPTER_MODULES
    assert set(ch3.EXAMPLES) == {"ch3-quadrotor", "ch3-quadrotor-known", "ch3-quadrotor-position"}


def _tracking(c):
    t = c["t"]
    att = np.degrees(
        np.max(
            np.abs(
                np.stack([c["phi"] - c["phi_d"], c["theta"] - c["theta_d"], c["psi"] - c["psi_d"]])
            ),
            axis=0,
        )
    )
    return t, att, np.abs(c["z"] - c["z_d"])


def test_scenario_a_known_parameters(known):
    out, m = known
    header, c = _read(out / "trajectory.csv")
    assert header == EXAMPLE_COLUMNS
    t, att, ez = _tracking(c)
    # docs/ch03-quadrotor.md §5.5 Scenario A, tightened to this reproduction (observed in brackets)
    assert att[t >= 1.2].max() < 1.0  # [0.40]
    assert att[t >= 2.0].max() < 0.08  # [0.038]
    assert att[t >= 3.0].max() < 0.005  # [0.0021]
    assert ez[t >= 1.3].max() < 0.5  # [0.26]
    assert ez[t >= 2.0].max() < 0.07  # [0.034]
    assert ez[t >= 3.0].max() < 0.006  # [0.0026]
    assert np.degrees(np.abs(np.stack([c["phi"], c["theta"], c["psi"]]))).max() < 23.0
    assert c["z"].min() > -10.1
    # the spec's independent sample table (two languages agreeing to 1e-14)
    for row in ch3.SPEC_TABLE_A:
        i = int(np.argmin(np.abs(t - row[0])))
        got = np.degrees([c["phi"][i], c["theta"][i], c["psi"][i], c["phi_r"][i]])
        assert np.abs(got - row[[1, 2, 3, 5]]).max() < 0.005  # [5e-4]
        assert abs(c["z"][i] - row[4]) < 0.002 and abs(c["z_r"][i] - row[6]) < 0.002
    # the printed example needs negative PWM^2 to hover in convention L (spec M3)
    assert np.all(np.array([c[f"p2_{k}"][-1] for k in range(1, 5)]) < 0.0)


def test_scenario_b_adaptive(adaptive):
    out, m = adaptive
    header, c = _read(out / "trajectory.csv")
    assert header == EXAMPLE_COLUMNS
    t, att, ez = _tracking(c)
    assert att[t >= 1.3].max() < 1.0  # [0.38]
    assert att[t >= 2.0].max() < 0.1  # [0.045]
    assert ez[t >= 1.3].max() < 0.5  # [0.21]
    assert ez[t >= 2.0].max() < 0.1  # [0.047]
    # figure level: no initial overshoot of the 22.5 deg start, altitude overshoot < 0.3 m
    assert np.degrees(np.abs(np.stack([c["phi"], c["theta"], c["psi"]]))).max() < 23.0
    assert c["z"].min() > -10.3
    # estimates drift but stay bounded (spec: no convergence to Theta^* is claimed)
    assert m["theta1_err_fro_max"] < 100.0  # [52.6]
    assert m["theta2_err_fro_max"] < 0.3  # [0.104]
    assert np.all(np.isfinite(np.stack(list(c.values()))))


def test_position_circle_with_model_error(position):
    out, m = position
    header, c = _read(out / "trajectory.csv")
    assert header == POSITION_COLUMNS
    t = c["t"]
    assert t[-1] == pytest.approx(60.0)
    err = np.sqrt((c["x"] - c["x_d"]) ** 2 + (c["y"] - c["y_d"]) ** 2 + (c["z"] - c["z_d"]) ** 2)
    assert err[t >= 10.0].max() < 0.02  # [0.0081 m], 30 % mass and 20 % inertia error
    radius = np.hypot(c["x"], c["y"])
    assert np.abs(radius[t >= 10.0] - 5.0).max() < 0.02
    p2 = np.stack([c[f"p2_{k}"] for k in range(1, 5)])
    assert p2.min() >= -1e-9 and p2.max() <= 1.0 + 1e-9
    # every-step figures (the CSV is sampled at 100 Hz) of the controller's own command,
    # before the clamp to the box (which only removes round-off)
    assert m["p2_min"] >= -1e-12 and m["p2_max"] <= m["p2_bound"] * (1 + 1e-12)
    assert m["p2_rate_max_per_s"] <= m["p2_rate_bound_per_s"] * (1 + 1e-9)
    # estimates bounded over the 60 s flight
    assert m["theta1_err_fro_max"] < 10.0  # [3.1]
    assert m["theta2_err_fro_max"] < 1e-2  # [2.5e-4]
