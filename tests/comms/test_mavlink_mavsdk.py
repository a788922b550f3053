"""MAVSDK (the real 4.x native client) against a real-time refswarm SITL vehicle (issue 6)."""

from __future__ import annotations

import asyncio
import csv
import json
import math
import time

import pytest
from udp_helpers import mavsdk_module  # noqa: E402

mavsdk = mavsdk_module()  # required under CI, a truthful skip elsewhere
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync  # noqa: E402
from udp_helpers import first_item, free_udp_port  # noqa:E402

HOME = (47.397742, 8.545594, 488.0)
GOAL = (3.0, -2.0, -11.0)


def _truth(path):
    with open(path) as f:
        return [
            {k: (v if k == "mode" else float(v)) for k, v in row.items()}
            for row in csv.DictReader(f)
        ]


async def _session(port: int, truth_path):
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    out = {}
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=10)
        assert system is not None, "MAVSDK found no autopilot"
        tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        out["mode0"] = await first_item(tel.subscribe_flight_mode())
        out["armed0"] = await first_item(tel.subscribe_armed())
        pv = await first_item(tel.subscribe_position_velocity_ned())
        out["pv_wall"] = time.time()
        out["pv"] = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
        gp = await first_item(tel.subscribe_position())
        out["global"] = (gp.latitude_deg, gp.longitude_deg, gp.relative_altitude_m)
        home = await first_item(tel.subscribe_home())
        out["home"] = (home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        await action.arm()
        await offboard.set_position_ned(PositionNedYaw(*GOAL, 30.0))
        await offboard.start()
        out["mode_offboard"] = await first_item(tel.subscribe_flight_mode())
        t0 = time.monotonic()
        dist = math.inf
        while time.monotonic() - t0 < 25.0:
            pv = await first_item(tel.subscribe_position_velocity_ned())
            p = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
            dist = math.dist(p, GOAL)
            if dist < 0.5:
                break
            await asyncio.sleep(0.2)
        out["reach_s"] = time.monotonic() - t0
        out["dist"] = dist
        out["yaw_deg"] = (await first_item(tel.subscribe_attitude_euler())).yaw_deg
    out["stream_stopped_wall"] = time.time()  # MAVSDK destroyed: the setpoint stream stops
    # a fresh MAVSDK instance watches the vehicle react to the loss
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=10)
        tel = TelemetryAsync(system)
        t0 = time.monotonic()
        mode = None
        while time.monotonic() - t0 < 4.0:
            mode = await first_item(tel.subscribe_flight_mode())
            if mode == FlightMode.HOLD:
                break
            await asyncio.sleep(0.1)
        out["mode_after_loss"] = mode
        await asyncio.sleep(1.0)
    return out


def test_mavsdk_reads_telemetry_arms_flies_offboard_and_holds_on_stream_loss(
    sitl_factory, tmp_path
):
    port = free_udp_port()
    truth = tmp_path / "truth.csv"
    sitl = sitl_factory(
        ["--bind", "127.0.0.1:0", "--api-port", str(port), "--gcs-port", "0",
         "--truth", str(truth), "--tlog", str(tmp_path / "v1.tlog"), "--duration", "60"]
    )  # fmt: skip
    out = asyncio.run(asyncio.wait_for(_session(port, truth), 55))
    assert sitl.stop() == 0
    assert "Traceback" not in sitl.stderr
    rows = _truth(truth)
    # telemetry matches the simulation: MAVSDK's NED position vs the simulated state at that time
    row = min(rows, key=lambda r: abs(r["wall"] - out["pv_wall"]))
    assert math.dist(out["pv"], (row["x"], row["y"], row["z"])) < 0.05
    assert out["mode0"] == FlightMode.HOLD and out["armed0"] is True  # no mission: HOLD
    assert out["global"][0] == pytest.approx(HOME[0], abs=1e-6)
    assert out["global"][1] == pytest.approx(HOME[1], abs=1e-6)
    assert out["global"][2] == pytest.approx(10.0, abs=0.05)
    assert out["home"] == pytest.approx(HOME, abs=1e-3)  # float32 altitude
    # offboard: mode reported, goal reached within 0.5 m, commanded yaw flown
    assert out["mode_offboard"] == FlightMode.OFFBOARD
    assert out["dist"] < 0.5, out
    assert out["yaw_deg"] == pytest.approx(30.0, abs=3.0)
    # stream loss -> HOLD, seen by MAVSDK, about COM_OF_LOSS_T = 1 s after the last setpoint
    assert out["mode_after_loss"] == FlightMode.HOLD
    # the delay, from the vehicle's own log: last MAVSDK setpoint received -> "lost" STATUSTEXT
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tmp_path / "v1.tlog"))
    last_sp = lost = None
    while (m := log.recv_match(type=["SET_POSITION_TARGET_LOCAL_NED", "STATUSTEXT"])) is not None:
        if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and m.get_srcSystem() == 245:
            assert m.type_mask == 0x09F8  # what MAVSDK's set_position_ned sends
            last_sp = m._timestamp
        elif m.get_type() == "STATUSTEXT" and "lost" in m.text and lost is None:
            lost = m._timestamp
    assert last_sp is not None and lost is not None
    # COM_OF_LOSS_T = 1 s, a wall-clock timer (a faster machine does not shorten it), checked
    # at every 5 ms control step; both times come from the vehicle's own log.  Measured
    # 1.02 s with a CPU hog on both cores: 0.48 s of scheduling headroom.
    assert 0.99 < lost - last_sp < 1.5, lost - last_sp
    print(f"MAVSDK: goal reached to {out['dist']:.2f} m in {out['reach_s']:.1f} s; "
          f"stream loss -> hold after {lost - last_sp:.3f} s")  # fmt: skip
    # and it holds where it was (within 0.6 m of the goal over the next second)
    held = [r for r in rows if lost <= r["wall"] <= lost + 1.0]
    assert held and all(r["mode"] == "hold" for r in held[1:])
    assert max(math.dist((r["x"], r["y"], r["z"]), GOAL) for r in held) < 0.6
    summary = json.loads(sitl.stdout.strip().splitlines()[-1].split("refswarm sitl: ", 1)[1])
    # MAVSDK streams its offboard setpoint at 20 Hz for at least the flight to the goal: at
    # least half of that rate arrives on a loaded machine (it was "> 50": 50 under load)
    assert summary["setpoints"] >= max(10, 10.0 * out["reach_s"]), (summary, out["reach_s"])
    assert summary["rejected"] == 0
    assert summary["stopped_by"] == "signal"
