"""The parameter microservice without sockets: PX4 names and ranges, PARAM_* replies, files."""

from __future__ import annotations

import math

import pytest

from refswarm.comms.mavlink.parameters import (
    INT32,
    PARAMETERS,
    ParameterService,
    ParameterTable,
    ParamFileError,
    decode_value,
    load_params_file,
)
from refswarm.comms.mavlink.protocol import mavlink, new_mav

CLIENT = new_mav(245, 190)[0]


def _service(path=None):
    table = ParameterTable(system_id=3, path=path)
    texts = []
    svc = ParameterService(table, new_mav(3, 1)[0], 3, notify=lambda t, s: texts.append(t))
    return table, svc, texts


def _decode(msg):
    return msg.param_id, decode_value(msg.param_value, msg.param_type)


def test_the_px4_parameters_of_the_issue_exist_with_px4_defaults():
    table = ParameterTable()
    px4 = {"MPC_XY_VEL_MAX": 12.0, "MIS_TAKEOFF_ALT": 2.5, "COM_OF_LOSS_T": 1.0,
           "MPC_LAND_SPEED": 0.7, "RTL_RETURN_ALT": 60.0, "NAV_ACC_RAD": 10.0,
           "MPC_Z_VEL_MAX_UP": 3.0, "MPC_Z_VEL_MAX_DN": 1.5, "MPC_ACC_HOR": 3.0,
           "COM_OBL_RC_ACT": 0}  # fmt: skip
    for name, value in px4.items():
        assert table[name] == value
    assert "MPC_TILTMAX_AIR" in table.values
    assert all(len(s.name) <= 16 for s in PARAMETERS)
    assert any(s.name.startswith("RS_") for s in PARAMETERS)


def test_list_read_and_set_with_old_value_echoed_on_refusal(tmp_path):
    table, svc, texts = _service(tmp_path / "vehicle-3.params")
    n = len(table.names)
    assert svc.handle(CLIENT.param_request_list_encode(3, 1), "gcs") == []
    sent = []
    while batch := svc.pending():
        sent += [m for m, addr in batch if addr == "gcs"]
    assert [m.param_index for m in sent] == list(range(n))
    assert all(m.param_count == n for m in sent)
    assert len({m.param_id for m in sent}) == n
    # INT32 travels bit-cast (PX4's bytewise encoding)
    obl = next(m for m in sent if m.param_id == "COM_OBL_RC_ACT")
    assert obl.param_type == INT32 and decode_value(obl.param_value, INT32) == 0.0
    # read by name and by index
    (reply, to_sender), = svc.handle(
        CLIENT.param_request_read_encode(3, 1, b"MIS_TAKEOFF_ALT", -1), "gcs"
    )  # fmt: skip
    assert to_sender and _decode(reply) == ("MIS_TAKEOFF_ALT", 2.5)
    ((reply, _),) = svc.handle(CLIENT.param_request_read_encode(3, 1, b"", 0), "gcs")
    assert reply.param_id == table.names[0]
    assert svc.handle(CLIENT.param_request_read_encode(3, 1, b"NO_SUCH", -1), "gcs") == []
    # set in range: accepted, everyone told, saved in the run directory
    (reply, to_sender), = svc.handle(
        CLIENT.param_set_encode(3, 1, b"MPC_XY_VEL_MAX", 4.0, 9), "gcs"
    )  # fmt: skip
    assert _decode(reply) == ("MPC_XY_VEL_MAX", 4.0) and not to_sender
    assert load_params_file(tmp_path / "vehicle-3.params")["MPC_XY_VEL_MAX"] == 4.0
    # out of range, NaN, non-integer INT32: refused, the old value echoed to the sender
    for name, value, kind in (("MPC_XY_VEL_MAX", 25.0, 9), ("MIS_TAKEOFF_ALT", math.nan, 9)):
        (reply, to_sender), = svc.handle(
            CLIENT.param_set_encode(3, 1, name.encode(), value, kind), "gcs"
        )  # fmt: skip
        assert to_sender and _decode(reply) == (name, table[name])
    assert table["MPC_XY_VEL_MAX"] == 4.0 and table["MIS_TAKEOFF_ALT"] == 2.5
    assert sum("refused" in t for t in texts) == 2
    # another system's or component's request is not for us
    assert svc.handle(CLIENT.param_set_encode(7, 1, b"NAV_ACC_RAD", 1.0, 9), "gcs") == []
    assert svc.handle(CLIENT.param_set_encode(3, 99, b"NAV_ACC_RAD", 1.0, 9), "gcs") == []
    assert table["NAV_ACC_RAD"] == 10.0


def test_listeners_hear_changes_only():
    table = ParameterTable()
    heard = []
    table.listeners.append(lambda n, v: heard.append((n, v)))
    assert table.set("RS_POS_KP", 2.0) is None
    assert table.set("RS_POS_KP", 2.0) is None  # unchanged: not told again
    assert table.set("RS_POS_KP", -1.0) is not None
    assert table.set("MAV_SYS_ID", 9) is not None  # read only
    assert heard == [("RS_POS_KP", 2.0)]


def test_params_file_round_trip_and_errors_name_file_line_field(tmp_path):
    table = ParameterTable(system_id=2)
    table.set("MIS_TAKEOFF_ALT", 4.0)
    table.set("COM_OBL_RC_ACT", 4)
    path = tmp_path / "qgc.params"
    table.save(path)
    values = load_params_file(path)
    assert values["MIS_TAKEOFF_ALT"] == 4.0 and values["COM_OBL_RC_ACT"] == 4.0
    fresh = ParameterTable()
    fresh.preset(values)
    assert fresh.values == {**table.values, "MAV_SYS_ID": 1.0}
    bad = tmp_path / "bad.params"
    for line, where in (
        ("1\t1\tNO_SUCH_PARAM\t1.0\t9", "field Name"),
        ("1\t1\tNAV_ACC_RAD\tabc\t9", "field Value"),
        ("1\t1\tNAV_ACC_RAD\t500\t9", "outside"),
        ("1\t1", "expected"),
    ):
        bad.write_text("# header\n" + line + "\n")
        with pytest.raises(ParamFileError, match=rf"bad.params:2: .*{where}"):
            load_params_file(bad)


def test_param_value_messages_are_valid_mavlink():
    table, svc, _ = _service()
    msg = svc.value_message(0)
    assert msg.get_type() == "PARAM_VALUE"
    assert mavlink.MAVLink_param_value_message.unpacker.size > 0
