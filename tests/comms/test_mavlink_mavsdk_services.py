"""MAVSDK 4.x (the real native client) using parameters, missions, COMMAND_INT and PX4 state.

Two sessions against a real-time ``refswarm sitl`` over UDP (issue 15):

- from the ground: health ``is_armable``, landed state through arm / takeoff / mission / land,
  parameters read and written (MIS_TAKEOFF_ALT sets the takeoff height), a mission uploaded,
  downloaded equal, flown to completion, then a landing that disarms on the ground;
- in the air: MPC_XY_VEL_MAX caps a body-frame offboard velocity, goto_location (COMMAND_INT
  DO_REPOSITION) reaches its point within NAV_ACC_RAD, return_to_launch lands at home.

Every wait is for a condition with a generous timeout; no elapsed time is asserted.
"""

from __future__ import annotations

import asyncio
import csv
import json
import math

import pytest
from udp_helpers import mavsdk_module

mavsdk = mavsdk_module()  # required under CI, a truthful skip elsewhere
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityBodyYawspeed  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync  # noqa: E402
from udp_helpers import first_item, free_udp_port  # noqa: E402

from refswarm.comms.mavlink.geodesy import to_global  # noqa: E402
from refswarm.comms.mavlink.parameters import PARAMETERS  # noqa: E402

HOME = (47.397742, 8.545594, 488.0)


async def _until(gen_factory, pred, timeout: float):
    """The first item of a fresh subscription satisfying ``pred`` (TimeoutError otherwise)."""

    async def take():
        async for item in gen_factory():
            if pred(item):
                return item

    return await asyncio.wait_for(take(), timeout)


async def _connect(m, port):
    await m.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = await m.first_autopilot(timeout_s=10)
    assert system is not None, "MAVSDK found no autopilot"
    return system


def _cfg():
    return Configuration.create_with_component_type(ComponentType.GROUND_STATION)


async def _ground_session(port: int):
    out = {}
    async with Mavsdk(_cfg()) as m:
        system = await _connect(m, port)
        tel, action = TelemetryAsync(system), ActionAsync(system)
        param, mission = ParamAsync(system), MissionAsync(system)
        out["health"] = await _until(tel.subscribe_health, lambda h: h.is_armable, 15)
        out["landed0"] = await first_item(tel.subscribe_landed_state(), 10)
        out["xy_vel_max"] = await param.get_param_float("MPC_XY_VEL_MAX")
        every = await param.get_all_params()
        out["all_params"] = {p.name for p in every.float_params} | {
            p.name for p in every.int_params
        }
        await action.set_takeoff_altitude(3.0)
        out["takeoff_alt"] = await action.get_takeoff_altitude()
        await param.set_param_float("NAV_ACC_RAD", 1.0)
        try:
            await param.set_param_float("MPC_XY_VEL_MAX", 55.0)  # out of range
            out["bad_set"] = "accepted"
        except Exception as exc:  # noqa: BLE001 - MAVSDK's ParamError
            out["bad_set"] = type(exc).__name__
        out["xy_vel_max_after"] = await param.get_param_float("MPC_XY_VEL_MAX")
        await action.arm()
        await asyncio.sleep(0.5)
        out["landed_armed"] = await first_item(tel.subscribe_landed_state(), 5)
        await action.takeoff()
        out["in_air"] = await _until(tel.subscribe_in_air, lambda v: v, 20)
        await _until(tel.subscribe_flight_mode, lambda f: f == FlightMode.HOLD, 30)
        await asyncio.sleep(2.0)
        out["hover_alt"] = (await first_item(tel.subscribe_position(), 5)).relative_altitude_m
        # a 3-waypoint mission: upload, download, fly
        pts = [(6.0, 0.0, 3.0), (6.0, 6.0, 4.0), (0.0, 6.0, 3.0)]
        items = []
        for n, e, alt in pts:
            lat, lon, _ = to_global(HOME, (n, e, 0.0))
            items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt,
                                     speed_m_s=3.0, is_fly_through=True))  # fmt: skip
        await mission.upload_mission(MissionPlan(items))
        down = await mission.download_mission()
        out["down"] = [(i.latitude_deg, i.longitude_deg, i.relative_altitude_m, i.speed_m_s)
                       for i in down.mission_items]  # fmt: skip
        out["up"] = [(i.latitude_deg, i.longitude_deg, i.relative_altitude_m, i.speed_m_s)
                     for i in items]  # fmt: skip
        await mission.start_mission()
        out["mode_mission"] = await _until(
            tel.subscribe_flight_mode, lambda f: f == FlightMode.MISSION, 10
        )
        progress = await _until(mission.subscribe_mission_progress,
                                lambda p: p.current == p.total, 60)  # fmt: skip
        out["progress"] = (progress.current, progress.total)
        out["finished"] = await mission.is_mission_finished()
        await action.land()
        out["landed_end"] = await _until(
            tel.subscribe_landed_state, lambda s: s == LandedState.ON_GROUND, 40
        )
        out["armed_end"] = await _until(tel.subscribe_armed, lambda a: not a, 15)
        out["final"] = await first_item(tel.subscribe_position_velocity_ned(), 5)
    return out


def _summary(sitl):
    return json.loads(sitl.stdout.strip().splitlines()[-1].split("refswarm sitl: ", 1)[1])


def test_mavsdk_params_takeoff_mission_and_landing_from_the_ground(sitl_factory, tmp_path):
    port = free_udp_port()
    sitl = sitl_factory(
        ["--bind", "127.0.0.1:0", "--api-port", str(port), "--gcs-port", "0", "--on-ground",
         "--run-dir", str(tmp_path), "--tlog", str(tmp_path / "v1.tlog"), "--duration", "170"]
    )  # fmt: skip
    out = asyncio.run(asyncio.wait_for(_ground_session(port), 160))
    assert sitl.stop() == 0 and "Traceback" not in sitl.stderr
    assert out["health"].is_armable
    assert out["landed0"] == LandedState.ON_GROUND
    assert out["landed_armed"] == LandedState.ON_GROUND  # armed, still on the ground
    assert out["xy_vel_max"] == 12.0 and out["takeoff_alt"] == 3.0
    assert out["all_params"] == {s.name for s in PARAMETERS}  # get_all_params returns
    assert out["xy_vel_max_after"] == 12.0, out["bad_set"]  # out of range: refused
    assert out["in_air"] is True
    assert out["hover_alt"] == pytest.approx(3.0, abs=0.1)  # MIS_TAKEOFF_ALT
    assert len(out["down"]) == 3
    for up, down in zip(out["up"], out["down"], strict=True):
        assert up == pytest.approx(down, abs=1e-6)
    assert out["mode_mission"] == FlightMode.MISSION
    assert out["progress"] == (3, 3) and out["finished"] is True
    assert out["landed_end"] == LandedState.ON_GROUND and out["armed_end"] is False
    assert out["final"].position.down_m == pytest.approx(0.0, abs=0.02)  # resting on the ground
    saved = (tmp_path / "vehicle-1.params").read_text()
    assert "MIS_TAKEOFF_ALT\t3.0" in saved and "NAV_ACC_RAD\t1.0" in saved
    s = _summary(sitl)
    assert s["armed"] is False and s["mission_refused"] == 0


async def _air_session(port: int, goal_ne):
    out = {}
    async with Mavsdk(_cfg()) as m:
        system = await _connect(m, port)
        tel, action = TelemetryAsync(system), ActionAsync(system)
        param, offboard = ParamAsync(system), OffboardAsync(system)
        await param.set_param_float("MPC_XY_VEL_MAX", 2.0)
        await param.set_param_float("NAV_ACC_RAD", 0.5)
        await offboard.set_velocity_body(VelocityBodyYawspeed(5.0, 0.0, 0.0, 0.0))
        await offboard.start()
        await _until(tel.subscribe_flight_mode, lambda f: f == FlightMode.OFFBOARD, 10)
        await asyncio.sleep(4.0)
        await offboard.stop()
        # goto (COMMAND_INT DO_REPOSITION, altitude AMSL)
        lat, lon, _ = to_global(HOME, (*goal_ne, 0.0))
        await action.goto_location(lat, lon, HOME[2] + 12.0, 0.0)

        def near(pv):
            p = pv.position
            return math.dist((p.north_m, p.east_m, p.down_m), (*goal_ne, -12.0)) < 0.5

        out["goto"] = await _until(tel.subscribe_position_velocity_ned, near, 60)
        await action.set_return_to_launch_altitude(13.0)
        out["rtl_alt"] = await action.get_return_to_launch_altitude()
        await action.return_to_launch()
        out["mode_rtl"] = await _until(
            tel.subscribe_flight_mode, lambda f: f == FlightMode.RETURN_TO_LAUNCH, 10
        )
        out["armed_end"] = await _until(tel.subscribe_armed, lambda a: not a, 90)
        out["final"] = await first_item(tel.subscribe_position_velocity_ned(), 5)
    return out


def test_mavsdk_body_velocity_capped_goto_and_return_to_launch(sitl_factory, tmp_path):
    port = free_udp_port()
    tlog, truth = tmp_path / "v1.tlog", tmp_path / "truth.csv"
    sitl = sitl_factory(
        ["--bind", "127.0.0.1:0", "--api-port", str(port), "--gcs-port", "0",
         "--tlog", str(tlog), "--truth", str(truth), "--duration", "170"]
    )  # fmt: skip
    out = asyncio.run(asyncio.wait_for(_air_session(port, (12.0, -6.0)), 160))
    assert sitl.stop() == 0 and "Traceback" not in sitl.stderr
    # offboard body velocity 5 m/s forward (north, yaw 0): the TARGET never exceeds 2 m/s
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    speeds, mode = [], None
    while (m := log.recv_match(type=["POSITION_TARGET_LOCAL_NED", "HEARTBEAT"])) is not None:
        if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
            mode = m.custom_mode >> 16 & 0xFF
        elif m.get_type() == "POSITION_TARGET_LOCAL_NED" and mode == 6:  # in OFFBOARD
            speeds.append(math.hypot(m.vx, m.vy))
    assert len(speeds) > 20 and max(speeds) <= 2.0 + 1e-6
    with open(truth) as f:
        rows = [r for r in csv.DictReader(f) if r["mode"] == "offboard"]
    # the vehicle settles at the cap (its transient overshoot is the cascade's lag, not a
    # command: docs/mavlink.md)
    last = [float(r["vx"]) for r in rows if float(r["t"]) > float(rows[-1]["t"]) - 1.0]
    assert len(last) >= 5 and sum(last) / len(last) == pytest.approx(2.0, abs=0.15)
    assert max(abs(float(r["vy"])) for r in rows) < 0.2  # forward = north
    mode = out["mode_rtl"]
    assert mode == FlightMode.RETURN_TO_LAUNCH and out["rtl_alt"] == 13.0
    p = out["final"].position
    assert math.hypot(p.north_m, p.east_m) < 0.5 and p.down_m == pytest.approx(0.0, abs=0.02)
    s = _summary(sitl)
    assert s["armed"] is False and s["rejected"] == 0 and s["setpoints"] > 20
