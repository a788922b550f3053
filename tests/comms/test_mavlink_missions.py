"""The mission microservice without sockets: transfers, PX4's MISSION_ACK errors, plan files."""

from __future__ import annotations

import json
import math

import pytest

from refswarm.comms.mavlink.missions import MissionItem, MissionProtocol, PlanFileError, load_plan
from refswarm.comms.mavlink.protocol import mavlink, new_mav

M = mavlink
GCS = new_mav(255, 190)[0]
OTHER = new_mav(250, 190)[0]
LAT, LON = 47.397742, 8.545594


def _wp(k: int, cmd=M.MAV_CMD_NAV_WAYPOINT, seq=None, frame=6, p1=0.0, mav=GCS):
    lat, lon = int((LAT + 1e-5 * k) * 1e7), int(LON * 1e7)
    return mav.mission_item_int_encode(1, 1, k if seq is None else seq, frame, cmd, 0, 1,
                                       p1, 0.5, 0, math.nan, lat, lon, 5.0 + k, 0)  # fmt: skip


def _kinds(replies):
    out = []
    for m, _ in replies:
        t = m.get_type()
        out.append((t, m.type) if t == "MISSION_ACK" else (t, getattr(m, "seq", None)))
    return out


def _req(seq):
    return ("MISSION_REQUEST_INT", seq)


def _ack(result):
    return ("MISSION_ACK", result)


def test_upload_download_round_trip():
    mp = MissionProtocol(new_mav(1, 1)[0], 1)
    assert _kinds(mp.handle(GCS.mission_count_encode(1, 1, 3, 0), "gcs", 0.0)) == [_req(0)]
    assert _kinds(mp.handle(_wp(0), "gcs", 0.1)) == [_req(1)]
    assert _kinds(mp.handle(_wp(1), "gcs", 0.2)) == [_req(2)]
    assert _kinds(mp.handle(_wp(2), "gcs", 0.3)) == [_ack(M.MAV_MISSION_ACCEPTED)]
    assert len(mp.items) == 3 and mp.changed
    ((count, _),) = mp.handle(GCS.mission_request_list_encode(1, 1, 0), "gcs", 0.4)
    assert count.count == 3
    for k in range(3):
        ((item, to),) = mp.handle(GCS.mission_request_int_encode(1, 1, k, 0), "gcs", 0.5)
        sent = _wp(k)
        assert to == "gcs" and item.get_type() == "MISSION_ITEM_INT"
        for f in ("seq", "frame", "command", "x", "y", "z", "param1", "param2"):
            assert getattr(item, f) == getattr(sent, f), f
        assert math.isnan(item.param4)
    # clear, set current
    assert _kinds(mp.handle(GCS.mission_set_current_encode(1, 1, 7), "gcs", 0.6)) == [
        _ack(M.MAV_MISSION_INVALID_SEQUENCE)
    ]
    assert mp.handle(GCS.mission_set_current_encode(1, 1, 2), "gcs", 0.6) == []
    assert mp.current == 2
    assert _kinds(mp.handle(GCS.mission_clear_all_encode(1, 1, 0), "gcs", 0.7)) == [
        _ack(M.MAV_MISSION_ACCEPTED)
    ]
    assert mp.items == []


def test_out_of_order_duplicates_and_missing_items_are_refused_as_px4_does():
    mp = MissionProtocol(new_mav(1, 1)[0], 1)
    mp.handle(GCS.mission_count_encode(1, 1, 3, 0), "gcs", 0.0)
    mp.handle(_wp(0), "gcs", 0.1)
    # a duplicate of item 0: ignored, item 1 requested again
    assert _kinds(mp.handle(_wp(0), "gcs", 0.2)) == [_req(1)]
    # item 2 before item 1 (item 1 missing): INVALID_SEQUENCE, item 1 requested again
    assert _kinds(mp.handle(_wp(2), "gcs", 0.3)) == [_ack(M.MAV_MISSION_INVALID_SEQUENCE),
                                                      _req(1)]  # fmt: skip
    # another client cannot start an upload meanwhile, nor inject items
    assert _kinds(mp.handle(OTHER.mission_count_encode(1, 1, 1, 0), "x", 0.3)) == [
        _ack(M.MAV_MISSION_DENIED)
    ]
    assert mp.handle(_wp(1, mav=OTHER), "x", 0.3) == []
    assert mp.items == []  # nothing stored until complete
    mp.handle(_wp(1), "gcs", 0.4)
    assert _kinds(mp.handle(_wp(2), "gcs", 0.5)) == [_ack(M.MAV_MISSION_ACCEPTED)]
    assert len(mp.items) == 3


@pytest.mark.parametrize(
    ("item", "result"),
    [
        (_wp(0, cmd=M.MAV_CMD_DO_SET_SERVO), M.MAV_MISSION_UNSUPPORTED),
        (_wp(0, frame=M.MAV_FRAME_LOCAL_NED), M.MAV_MISSION_UNSUPPORTED_FRAME),
        (_wp(0, p1=math.nan), M.MAV_MISSION_INVALID_PARAM1),
        (_wp(0, p1=-3.0), M.MAV_MISSION_INVALID_PARAM1),
    ],
)
def test_bad_items_end_the_upload_with_the_right_ack_and_keep_the_old_mission(item, result):
    mp = MissionProtocol(new_mav(1, 1)[0], 1)
    old = [MissionItem(M.MAV_CMD_NAV_WAYPOINT, x=1, y=1, z=5.0)]
    mp.store(old)
    mp.handle(GCS.mission_count_encode(1, 1, 2, 0), "gcs", 0.0)
    assert _kinds(mp.handle(item, "gcs", 0.1)) == [_ack(result)]
    assert mp.items == old
    assert mp.handle(_wp(1), "gcs", 0.2) == []  # the transfer is over


def test_no_space_fence_types_and_timeouts():
    mp = MissionProtocol(new_mav(1, 1)[0], 1, retry=0.5, retries=3)
    assert _kinds(mp.handle(GCS.mission_count_encode(1, 1, 10_000, 0), "gcs", 0.0)) == [
        _ack(M.MAV_MISSION_NO_SPACE)
    ]
    assert _kinds(mp.handle(GCS.mission_count_encode(1, 1, 2, 1), "gcs", 0.0)) == [
        _ack(M.MAV_MISSION_UNSUPPORTED)
    ]
    ((count, _),) = mp.handle(GCS.mission_request_list_encode(1, 1, 1), "gcs", 0.0)
    assert count.count == 0 and count.mission_type == 1
    mp.handle(GCS.mission_count_encode(1, 1, 2, 0), "gcs", 0.0)
    assert mp.tick(0.4) == []
    assert _kinds(mp.tick(0.6)) == [_req(0)]
    assert _kinds(mp.tick(1.2)) == [_req(0)]
    assert _kinds(mp.tick(1.8)) == [_ack(M.MAV_MISSION_OPERATION_CANCELLED)]
    assert mp.tick(5.0) == []


def test_plan_files_load_and_name_file_and_field_on_error(tmp_path):
    plan = {
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "mission": {
            "plannedHomePosition": [LAT, LON, 488.0],
            "items": [
                {"type": "SimpleItem", "command": 22, "frame": 3, "autoContinue": True,
                 "params": [0, 0, 0, None, LAT, LON, 5]},
                {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
                 "params": [0, 0, 0, None, LAT + 1e-4, LON, 5]},
                {"type": "SimpleItem", "command": 20, "frame": 2, "autoContinue": True,
                 "params": [0, 0, 0, 0, 0, 0, 0]},
            ],
        },
    }  # fmt: skip
    path = tmp_path / "m.plan"
    path.write_text(json.dumps(plan))
    items, home = load_plan(path)
    assert home == (LAT, LON, 488.0)
    assert [i.command for i in items] == [22, 16, 20]
    assert items[1].x == round((LAT + 1e-4) * 1e7) and items[1].frame == 6
    assert math.isnan(items[0].param4)
    wpl = tmp_path / "m.waypoints"
    wpl.write_text(
        "QGC WPL 110\n"
        f"0\t1\t0\t16\t0\t0\t0\t0\t{LAT}\t{LON}\t488\t1\n"
        f"1\t0\t3\t16\t0\t0\t0\t0\t{LAT + 1e-4}\t{LON}\t10\t1\n"
    )
    items, home = load_plan(wpl)
    assert home == (LAT, LON, 488.0) and len(items) == 1 and items[0].z == 10.0
    plan["mission"]["items"][1]["command"] = 183  # DO_SET_SERVO
    path.write_text(json.dumps(plan))
    with pytest.raises(PlanFileError, match=r"m.plan: mission.items\[1\]: command 183"):
        load_plan(path)
    path.write_text("{not json")
    with pytest.raises(PlanFileError, match=r"m.plan:1: not JSON"):
        load_plan(path)
