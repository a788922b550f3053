"""Every ``refswarm reproduce`` name writes its figure, CSV (with the documented columns) and
metrics.  Runs in-process, so the simulations cached by the criteria tests are reused."""

import csv
import json

import pytest

from refswarm.missions.reproduce.registry import examples, reproduce

EXPECTED_COLUMNS = {
    "ch2-lienard-regulation": ["t", "x1", "x2", "xr1", "xr2", "u1", "du1", "t_b", "x1_b"],
    "ch2-lienard-tracking": ["t", "x1", "x2", "xr1", "xr2", "xd1", "xd2", "u1", "du1", "xd1_b"],
    "ch2-lienard-excessive": ["t", "x1", "x2", "xr1", "xr2", "xd1", "xd2", "u1", "du1"],
    "ch2-lienard-unaware": ["t", "x1", "x2", "xd1", "u1", "du1", "t_b", "x1_b", "du1_b"],
    "ch2-spacecraft": ["t", "x1", "x2", "x3", "xr3", "u3", "du3", "t_b", "x3_b", "du3_b"],
    "ch2-mu-amplitude": ["t", "x1", "xr1", "xd1", "u1", "du1", "t_b", "x1_b", "u1_b", "du1_b"],
    "ch2-mu-rate": ["t", "x1", "xr1", "xd1", "u1", "du1", "t_b", "x1_b", "u1_b", "du1_b"],
    **{
        name: ["t", "phi", "theta", "psi", "z", "phi_r", "theta_r", "psi_r", "z_r", "phi_d"]
        + ["theta_d", "psi_d", "z_d", "p2_1", "p2_2", "p2_3", "p2_4"]
        for name in ("ch3-quadrotor", "ch3-quadrotor-known")
    },
    "ch3-quadrotor-position": ["t", "x", "y", "z", "x_d", "y_d", "z_d", "phi", "theta", "psi"]
    + ["p2_1", "p2_2", "p2_3", "p2_4"],
    "ch5-internal-dynamics": ["a_l1", "re_lambda1_l1", "re_lambda2_l1", "a_l05", "re_lambda1_l05"],
    **{
        name: "t x y psi u v r x_d y_d e_d beta tau1 tau2".split() + est
        for name, est in (
            ("ch6-direct-circle", ["Theta1", "Theta4", "W1", "W20"]),
            ("ch6-direct-octomorphic", ["Theta1", "Theta4", "W1", "W20"]),
            ("ch6-dsc-circle", ["chi1", "chi2", "Theta1", "W20"]),
            ("ch6-indirect-circle", ["u_hat", "v_hat", "r_hat", "theta21", "theta23", "lambda2"]),
            ("ch6-indirect-octomorphic", ["u_hat", "theta21", "theta23", "t_b", "e_d_b"]),
        )
    },
}


#: Chapters 7-9 reproductions take 28-154 s each at their printed horizons: their writers run
#: on a 0.05-s horizon in tests/missions/test_reproduce_ch7_9.py (figure, columns, labels).
WRITTEN_HERE = [n for n in examples() if not n.startswith(("ch7-", "ch8-", "ch9-"))]


@pytest.mark.parametrize("name", WRITTEN_HERE)
def test_reproduction_writes_figure_csv_and_metrics(name, tmp_path):
    metrics = reproduce(name, tmp_path)
    png = (tmp_path / "figure.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    with open(tmp_path / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    for col in EXPECTED_COLUMNS.get(name, ["t"]):
        assert col in header, (name, col, header)
    assert len(rows) > 1000
    t = [float(r[0]) for r in rows[1:]]
    assert t == sorted(t) and t[0] == 0.0
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert set(saved) == set(metrics)
