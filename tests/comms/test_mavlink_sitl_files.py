"""``refswarm sitl --plan FILE --params FILE --run-dir DIR``: files loaded through the same code
paths as uploads, bad files reported in one line naming file, line and field."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from test_mavlink_qgc_handshake import QGC_MISSION_TIMEOUT, QGC_PARAM_TIMEOUT, Gcs
from udp_helpers import ROOT, free_udp_port

from refswarm.comms.mavlink.protocol import mavlink

M = mavlink
LAT, LON = 47.3977, 8.5456


def _plan(path, items, home=(LAT, LON, 500.0)):
    path.write_text(json.dumps({"fileType": "Plan", "version": 1, "mission": {
        "plannedHomePosition": list(home),
        "items": [{"type": "SimpleItem", "command": c, "frame": 3, "autoContinue": True,
                   "params": [0, 0, 0, None, la, lo, alt]} for c, la, lo, alt in items]}}))  # fmt: skip


def _cli(*args):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "refswarm", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)  # fmt: skip


@pytest.mark.parametrize(
    ("content", "suffix", "message"),
    [
        ('{"mission": {"items": [{"type": "SimpleItem", "command": 183, "frame": 3, '
         '"params": [0, 0, 0, 0, 0, 0, 0]}]}}', ".plan", "mission.items[0]: command 183"),
        ("{oops", ".plan", ":1: not JSON"),
        ("1\t1\tMPC_XY_VEL_MAX\t99\t9\n", ".params", ":1: field Value: MPC_XY_VEL_MAX=99"),
        ("1\t1\tNOT_A_PARAM\t1\t9\n", ".params", ":1: field Name: unknown parameter"),
    ],
)  # fmt: skip
def test_bad_plan_and_params_files_are_one_line_errors(tmp_path, content, suffix, message):
    path = tmp_path / f"bad{suffix}"
    path.write_text(content)
    flag = "--plan" if suffix == ".plan" else "--params"
    run = _cli("sitl", "--bind", "127.0.0.1:0", flag, str(path), "--duration", "0.1")
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and message in run.stderr, run.stderr
    assert str(path) in run.stderr


def test_plan_and_params_files_are_loaded_and_served(sitl_factory, tmp_path):
    plan = tmp_path / "m.plan"
    _plan(plan, [(22, LAT, LON, 4.0), (16, LAT + 1e-4, LON, 4.0), (20, 0, 0, 0)])
    params = tmp_path / "preset.params"
    params.write_text("# QGC\n1\t1\tMIS_TAKEOFF_ALT\t4.5\t9\n1\t1\tCOM_OBL_RC_ACT\t4\t6\n")
    port = free_udp_port()
    run_dir = tmp_path / "run"
    sitl = sitl_factory(
        ["--bind", "127.0.0.1:0", "--api-port", "0", "--gcs-port", str(port), "--plan", str(plan),
         "--params", str(params), "--run-dir", str(run_dir), "--duration", "30"]
    )  # fmt: skip
    gcs = Gcs(port)
    try:
        gcs.collect(5.0, until=lambda ms: any(m.get_type() == "HEARTBEAT" for m in ms))
        got = gcs.request(gcs.mav.mission_request_list_encode(1, 1, 0),
                          lambda ms: any(m.get_type() == "MISSION_COUNT" for m in ms),
                          QGC_MISSION_TIMEOUT)  # fmt: skip
        assert next(m for m in got if m.get_type() == "MISSION_COUNT").count == 3
        got = gcs.request(gcs.mav.mission_request_int_encode(1, 1, 1, 0),
                          lambda ms: any(m.get_type() == "MISSION_ITEM_INT" for m in ms),
                          QGC_MISSION_TIMEOUT)  # fmt: skip
        item = next(m for m in got if m.get_type() == "MISSION_ITEM_INT")
        assert (item.command, item.x, item.z) == (16, round((LAT + 1e-4) * 1e7), 4.0)
        # the planned home became the vehicle's home (HOME_POSITION)
        home = gcs.collect(3.0, until=lambda ms: any(m.get_type() == "HOME_POSITION" for m in ms))
        hp = next(m for m in home if m.get_type() == "HOME_POSITION")
        assert (hp.latitude, hp.altitude) == (round(LAT * 1e7), 500_000)
        got = gcs.request(gcs.mav.param_request_read_encode(1, 1, b"MIS_TAKEOFF_ALT", -1),
                          lambda ms: any(m.get_type() == "PARAM_VALUE" for m in ms),
                          QGC_PARAM_TIMEOUT)  # fmt: skip
        assert next(m for m in got if m.get_type() == "PARAM_VALUE").param_value == 4.5
    finally:
        gcs.sock.close()
    assert sitl.stop() == 0
    saved = (run_dir / "vehicle-1.params").read_text()
    assert "MIS_TAKEOFF_ALT\t4.5" in saved and "COM_OBL_RC_ACT\t4\t6" in saved
