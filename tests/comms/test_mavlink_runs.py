"""``refswarm run --mavlink`` / ``--stream-setpoints`` against real clients (issue 6, item 7).

One 4-vehicle ``quadrotor-formation`` run in ``--mavlink`` mode is watched through MAVProxy
(all four system ids routed to another port) and commanded by MAVSDK (vehicle 1: telemetry
matching the simulation, arm, offboard to a goal, hold on stream loss).  A second pair of runs
checks the setpoint streamer of one ``refswarm run`` driving the vehicles of another through
the PX4 offboard sequence at the requested rate.  Every process started (launchers, vehicle
processes, MAVProxy) is gone at teardown: each launcher runs in its own session, whose process
group is checked empty (and killed if it is not, which fails the test).
"""

from __future__ import annotations

import asyncio
import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from udp_helpers import (  # noqa: E402
    MAVPROXY_INSTALL,
    ROOT,
    first_item,
    free_udp_block,
    free_udp_port,
    mavproxy_script,
    mavsdk_module,
)

from refswarm.comms.mavlink.protocol import DatagramParser, new_mav

MISSION = "quadrotor-formation"


class Run:
    """A ``refswarm run`` in its own session (process group); ``stop()`` ends it and checks
    that no process of the group survives."""

    def __init__(self, args: list[str], out: Path) -> None:
        self.out = out
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "refswarm", "run", MISSION, "--quiet", "--out", str(out),
             *args],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True,
        )  # fmt: skip
        self.pgid = self.proc.pid
        self.stdout = self.stderr = ""

    def stop(self, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            self.stdout, self.stderr = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.stdout, self.stderr = self.proc.communicate()
        return self.proc.returncode

    def leftovers(self) -> bool:
        """True (and the group killed) if a process of this run outlived it."""
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            try:
                os.killpg(self.pgid, 0)
            except ProcessLookupError:
                return False
            time.sleep(0.1)
        os.killpg(self.pgid, signal.SIGKILL)
        return True

    def vehicle_summary(self, i: int) -> dict:
        for line in (self.out / "logs" / f"vehicle-{i}.log").read_text().splitlines():
            if line.startswith(f"refswarm vehicle {i}: MAVLink "):
                return json.loads(line.split(" MAVLink ", 1)[1])
        raise AssertionError(f"vehicle {i} wrote no MAVLink summary")


@pytest.fixture
def runs():
    started: list[Run] = []

    def start(args, out) -> Run:
        r = Run(args, out)
        started.append(r)
        return r

    yield start
    left = []
    for r in started:
        r.stop()
        if r.leftovers():
            left.append(r.pgid)
    assert not left, f"processes of runs {left} outlived their launcher"


def _tlog(path: Path):
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    out = []
    while (m := log.recv_match()) is not None:
        out.append(m)
    return out


def _telemetry(path: Path, vid: int):
    with open(path) as f:
        return [
            {k: float(v) for k, v in row.items()}
            for row in csv.DictReader(f)
            if int(row["vehicle"]) == vid
        ]


class _Interp:
    """Linear interpolation of one vehicle's telemetry.csv columns, in NED."""

    def __init__(self, rows) -> None:
        import numpy as np

        self.np = np
        self.t = np.array([r["t"] for r in rows])
        self.cols = {k: np.array([r[k] for r in rows]) for k in rows[0]}

    def covers(self, t: float) -> bool:
        return len(self.t) > 1 and self.t[0] <= t <= self.t[-1]

    def ned(self, t: float, prefix: str):
        c = self.cols
        n = "px" if prefix == "p" else "ref_x"
        e = "py" if prefix == "p" else "ref_y"
        u = "pz" if prefix == "p" else "ref_z"
        f = self.np.interp
        return (f(t, self.t, c[n]), f(t, self.t, c[e]), -f(t, self.t, c[u]))


class Listener:
    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.parser = DatagramParser(new_mav(250, 190)[0])

    def collect(self, seconds: float):
        out = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data, _ = self.sock.recvfrom(4096)
            except TimeoutError:
                continue
            out.extend(self.parser.parse(data))
        return out

    def close(self) -> None:
        self.sock.close()


# --------------------------------------------------------------------------- MAVSDK + MAVProxy
GOAL = (6.0, -3.0, -8.0)


async def _mavsdk_session(port: int):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    out = {}
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=20)
        assert system is not None, "MAVSDK found no autopilot"
        tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        out["mode0"] = await first_item(tel.subscribe_flight_mode())
        pv = await first_item(tel.subscribe_position_velocity_ned())
        out["pv_wall"] = time.time()
        out["pv"] = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
        gp = await first_item(tel.subscribe_position())
        out["global"] = (gp.latitude_deg, gp.longitude_deg, gp.relative_altitude_m)
        await action.arm()
        await offboard.set_position_ned(PositionNedYaw(*GOAL, 0.0))
        await offboard.start()
        out["mode_offboard"] = await first_item(tel.subscribe_flight_mode())
        t0 = time.monotonic()
        dist = math.inf
        while time.monotonic() - t0 < 25.0:
            pv = await first_item(tel.subscribe_position_velocity_ned())
            dist = math.dist((pv.position.north_m, pv.position.east_m, pv.position.down_m), GOAL)
            if dist < 0.5:
                break
            await asyncio.sleep(0.2)
        out["reach_s"], out["dist"] = time.monotonic() - t0, dist
    # MAVSDK destroyed: its setpoint stream stops; a fresh instance watches the reaction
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
    out["FlightMode"] = FlightMode
    return out


def test_mavsdk_commands_vehicle_1_and_mavproxy_routes_all_four(runs, tmp_path):
    mavsdk_module()  # required under CI, a truthful skip elsewhere
    try:
        mavproxy = mavproxy_script()  # required under CI (missing fails the test)
    except pytest.skip.Exception:
        mavproxy = None  # outside CI: the MAVSDK part still runs, the routing part is skipped
    api, gcs, routed = free_udp_block(4), free_udp_port(), free_udp_port()
    out = tmp_path / "run"
    run = runs(
        ["--mavlink", "--duration", "60", "--mavlink-api-base", str(api),
         "--mavlink-gcs-port", str(gcs), "--mavlink-bind-base", "0"], out,
    )  # fmt: skip
    listener = Listener(routed)
    proxy = None
    if mavproxy is not None:
        proxy = subprocess.Popen(
            [sys.executable, mavproxy, f"--master=udpin:127.0.0.1:{gcs}",
             f"--out=udpout:127.0.0.1:{routed}", f"--state-basedir={tmp_path}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.PIPE,
            text=True, env=dict(os.environ, MAVLINK20="1"),
        )  # fmt: skip
    try:
        if proxy is not None:  # MAVProxy: all four system ids come through on the routed port
            seen: dict[int, object] = {}
            end = time.monotonic() + 30.0
            while time.monotonic() < end and len(seen) < 4:
                for m in listener.collect(0.2):
                    if m.get_type() == "LOCAL_POSITION_NED":
                        seen[m.get_srcSystem()] = m
            assert sorted(seen) == [1, 2, 3, 4]
        # MAVSDK on vehicle 1's developer-API port
        res = asyncio.run(asyncio.wait_for(_mavsdk_session(api), 60))
    finally:
        listener.close()
        if proxy is not None:
            proxy.terminate()
            try:
                proxy.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proxy.kill()
                proxy.wait(timeout=5)
    assert run.stop() == 130  # interrupted run: what was recorded is written
    assert "Traceback" not in run.stderr
    FlightMode = res["FlightMode"]
    assert res["mode0"] == FlightMode.MISSION  # flying its team reference
    assert res["mode_offboard"] == FlightMode.OFFBOARD
    # GLOBAL_POSITION_INT from the mission's home (the PX4 SITL default), near the origin
    assert abs(res["global"][0] - 47.397742) < 1e-3 and abs(res["global"][1] - 8.545594) < 1e-3
    assert -0.5 < res["global"][2] < 12.0
    assert res["dist"] < 0.5, res
    assert res["mode_after_loss"] == FlightMode.HOLD
    # the vehicle's log: telemetry = the simulation (telemetry.csv, same simulated time)
    log = _tlog(out / "vehicle-1.tlog")
    mine = [m for m in log if m.get_srcSystem() == 1]
    lpos = [m for m in mine if m.get_type() == "LOCAL_POSITION_NED"]
    rows = _telemetry(out / "telemetry.csv", 1)
    sim = _Interp(rows)
    compared = 0
    for m in lpos:
        t = m.time_boot_ms / 1000.0
        # linear interpolation of 10 Hz samples is exact to 2 cm where the motion is smooth:
        # not across the lift-off from the ground (a contact, ended by the first 2 s)
        if not sim.covers(t) or t < 2.0:
            continue
        compared += 1
        # team frame (North, East, Up) -> NED; linear interpolation of the 10 Hz samples
        assert math.dist((m.x, m.y, m.z), sim.ned(t, "p")) < 0.02, (t, m, sim.ned(t, "p"))
    assert compared > 100
    # what MAVSDK read is what the vehicle sent at that time
    near = min(lpos, key=lambda m: abs(m._timestamp - res["pv_wall"]))
    assert math.dist(res["pv"], (near.x, near.y, near.z)) < 0.3
    # offboard flew MAVSDK's setpoint instead of the team reference, then the loss -> hold
    sps = [m for m in log if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert sps and all(m.get_srcSystem() == 245 for m in sps)
    lost = [m for m in mine if m.get_type() == "STATUSTEXT" and "lost" in m.text]
    assert lost
    delay = lost[0]._timestamp - max(m._timestamp for m in sps if m._timestamp < lost[0]._timestamp)
    # COM_OF_LOSS_T = 1 s, a wall-clock timer checked at every 5 ms control step (a faster
    # machine does not shorten it); 1.02 s measured with a CPU hog on both cores
    # (test_mavlink_mavsdk.py, the same vehicle code): 0.58 s of scheduling headroom
    assert 0.99 < delay < 1.6, delay
    # the tracked target (POSITION_TARGET_LOCAL_NED) was the goal in offboard, and is the
    # team reference before: the first ones match telemetry.csv's ref columns
    targets = [m for m in mine if m.get_type() == "POSITION_TARGET_LOCAL_NED"]
    assert any(math.dist((m.x, m.y, m.z), GOAL) < 1e-3 for m in targets)
    # while it flew the team reference: before its first change of mode (arming holds it,
    # then offboard), announced by a STATUSTEXT sent before any target of the new mode
    # (comms/mavlink/endpoint.py::service); under load MAVSDK's first setpoint can come
    # more than one 10 Hz target after the arm, so the setpoint alone is not the limit
    changes = [
        m._timestamp
        for m in mine
        if m.get_type() == "STATUSTEXT" and m.text.startswith("Mode ") and m.text != "Mode MISSION"
    ]
    until = min([sps[0]._timestamp, *changes])
    matched = 0
    for m in targets:
        t = m.time_boot_ms / 1000.0
        if sim.covers(t) and m._timestamp < until:
            matched += 1
            assert math.dist((m.x, m.y, m.z), sim.ned(t, "ref_")) < 0.02, t
    assert matched > 10
    s1 = run.vehicle_summary(1)
    assert s1["offboard_steps"] > 0 and s1["rejected"] == 0 and s1["mode"] == "hold"
    for i in (2, 3, 4):  # the others flew their team references throughout
        s = run.vehicle_summary(i)
        assert s["mode"] == "mission" and s["offboard_steps"] == 0
        assert (out / f"vehicle-{i}.tlog").stat().st_size > 10_000
    print(f"MAVSDK: goal reached to {res['dist']:.2f} m in {res['reach_s']:.1f} s; "
          f"loss -> hold after {delay:.3f} s; {compared} telemetry samples = simulation")  # fmt: skip
    if mavproxy is None:
        pytest.skip(
            "the MAVSDK checks passed; MAVProxy routing was not checked: MAVProxy is not "
            f"installed (the README's test command runs `{MAVPROXY_INSTALL}`)"
        )


# --------------------------------------------------------------------------- streamer -> run
def test_stream_setpoints_of_one_run_drive_the_vehicles_of_another(runs, tmp_path):
    api = free_udp_block(4)
    rate = 40.0
    vehicles = runs(
        ["--mavlink", "--duration", "40", "--mavlink-api-base", str(api),
         "--mavlink-gcs-port", "0", "--mavlink-bind-base", "0"], tmp_path / "vehicles",
    )  # fmt: skip
    streamer = runs(
        ["--stream-setpoints", "udpin:127.0.0.1:{port}", "--stream-base-port", str(api),
         "--stream-rate", repr(rate), "--duration", "12"], tmp_path / "streamer",
    )  # fmt: skip
    try:
        streamer.proc.wait(timeout=45)
    except subprocess.TimeoutExpired:
        pytest.fail("the streaming run did not end")
    assert streamer.stop() in (0, 1), streamer.stderr  # ran (criteria: short run)
    assert vehicles.stop() == 130
    for r in (vehicles, streamer):
        assert "Traceback" not in r.stderr
    rates = []
    for i in (1, 2, 3, 4):
        st = streamer.vehicle_summary(i)["stream"]
        assert st["phase"] == "active", st  # streamed, OFFBOARD accepted, armed accepted
        assert st["vehicle_in_offboard"] and st["vehicle_armed"]
        v = vehicles.vehicle_summary(i)
        assert v["offboard_steps"] > 0 and v["rejected"] == 0
        log = _tlog(tmp_path / "vehicles" / f"vehicle-{i}.tlog")
        sps = [m for m in log if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
        assert sps and all(m.get_srcSystem() == 200 and m.target_system == i for m in sps)
        assert all(m.type_mask == 2048 for m in sps)  # position, velocity, acceleration, yaw
        # rate where the vehicle logged them (tlog time stamps), steady part of the stream
        ts = [m._timestamp for m in sps]
        n = len(ts)
        a, b = n // 10, n - 1 - n // 10
        rates.append((b - a) / (ts[b] - ts[a]))
        # the vehicle went OFFBOARD (PX4 custom mode 6 in its heartbeats) after > 1 s of stream
        hb = [m for m in log if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == i]
        off = [m._timestamp for m in hb if (m.custom_mode >> 16) & 0xFF == 6]
        assert off and off[0] - ts[0] > 1.0
        # and it flew the streamed reference: last position vs last setpoint
        lp = [m for m in log if m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() == i]
        last = sps[-1]
        assert math.dist((lp[-1].x, lp[-1].y, lp[-1].z), (last.x, last.y, last.z)) < 1.0
    assert all(abs(r / rate - 1.0) < 0.03 for r in rates), rates
    print("streamed rate per vehicle [Hz]: " + ", ".join(f"{r:.2f}" for r in rates))


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "argv, message",
    [
        (["target-detection", "--mavlink"], "not of kind quadrotor"),
        ([MISSION, "--mavlink", "--transport", "inproc"], "need --transport zenoh"),
        ([MISSION, "--stream-setpoints", "udpin:127.0.0.1:{port}", "--stream-rate", "5"],
         "--stream-rate"),
        ([MISSION, "--stream-setpoints", "udpin:127.0.0.1:{nope}"], "bad URL template"),
        ([MISSION, "--mavlink", "--home", "47,8"], "--home"),
    ],
)  # fmt: skip
def test_bad_mavlink_options_are_one_line_errors(argv, message, capsys, tmp_path):
    from refswarm.missions.cli import main

    assert main(["run", *argv, "--quiet", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
