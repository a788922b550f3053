"""A ground station's mission for the team: ``refswarm run quadrotor-formation --mavlink``
steered over real UDP with pymavlink, as QGroundControl would (issue 15, item 3).

One real-time run, watched on the ground-station port, every condition waited for with a
generous timeout (no elapsed time is asserted):

1. the operator (MAVSDK 4.x, required when CI is set; raw pymavlink where MAVSDK is not
   installed) puts the Master (system 1) in Hold and uploads a one-waypoint mission to it:
   nothing is decided (an upload alone does not fly, as in PX4); starting the mission makes it
   one route decision for the whole team;
2. the Master reports the team's progress (MISSION_CURRENT, MISSION_ITEM_REACHED for the
   waypoint; MAVSDK's mission progress reaches the total and the mission is finished); every
   vehicle reaches the waypoint plus its formation offset (the mission's
   vehicles share one desired trajectory, so the offsets are 0 and the cloud of references
   is centred on the waypoint), the minimum separation held;
3. a mission uploaded to vehicle 2 moves vehicle 2 alone: it flies to its own waypoint, its
   teammates stay at theirs, and no decision is made;
4. after the run (SIGTERM): decisions.json holds exactly one route decision, applied by all
   four vehicles; score.json: replicas bit-identical, separation >= 0.5 m.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from udp_helpers import ROOT, first_item, free_udp_block, free_udp_port, mavsdk_module

from refswarm.comms.mavlink.geodesy import to_global
from refswarm.comms.mavlink.protocol import DatagramParser, mavlink, new_mav, pack

M = mavlink
HOME = (47.397742, 8.545594, 488.0)  # the mission's home
WAYPOINT = (6.0, 6.0, -11.5)  # NED: the team's waypoint, about 5 m from where it flies
TOL_VEHICLE = 1.0  # [m] a vehicle from its offset waypoint: the cloud's radius (0.6 m) + tracking
TOL_CENTRE = 0.3  # [m] the centre of the four vehicles from the waypoint


class Gcs:
    """A ground station (system 255, component 190) on the run's ground-station port: every
    vehicle's telemetry arrives there, commands go to each vehicle's own port."""

    def __init__(self, port: int, bind_base: int) -> None:
        self.mav, self.sink = new_mav(255, 190)
        self.parser = DatagramParser(new_mav(255, 190)[0])
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.bind_base = bind_base
        self.msgs: list = []
        self.lock = threading.Lock()
        self.pos: dict[int, tuple[float, float, float]] = {}
        self._stop = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop:
            try:
                data, _ = self.sock.recvfrom(8192)
            except (TimeoutError, OSError):
                continue
            for m in self.parser.parse(data):
                with self.lock:
                    self.msgs.append(m)
                    if m.get_type() == "LOCAL_POSITION_NED":
                        self.pos[m.get_srcSystem()] = (m.x, m.y, m.z)

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2)
        self.sock.close()

    def send(self, sysid: int, msg) -> None:
        self.sock.sendto(pack(self.mav, self.sink, msg), ("127.0.0.1", self.bind_base + sysid - 1))

    def since(self, mark: int, sysid: int, kind: str) -> list:
        with self.lock:
            return [m for m in self.msgs[mark:] if m.get_srcSystem() == sysid
                    and m.get_type() == kind]  # fmt: skip

    def mark(self) -> int:
        with self.lock:
            return len(self.msgs)

    def wait(self, pred, timeout: float, what: str):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            got = pred()
            if got:
                return got
            time.sleep(0.05)
        pytest.fail(f"timed out waiting for {what}")

    def command(self, sysid: int, cmd: int, *params) -> int:
        """COMMAND_LONG, resent every 1.5 s until its COMMAND_ACK; the result."""
        p = list(params) + [0.0] * (7 - len(params))
        for _ in range(5):
            mark = self.mark()
            self.send(sysid, self.mav.command_long_encode(sysid, 1, cmd, 0, *p))
            end = time.monotonic() + 1.5
            while time.monotonic() < end:
                acks = [a for a in self.since(mark, sysid, "COMMAND_ACK") if a.command == cmd]
                if acks:
                    return acks[0].result
                time.sleep(0.02)
        pytest.fail(f"no COMMAND_ACK for command {cmd} from vehicle {sysid}")

    def upload(self, sysid: int, waypoints) -> int:
        """Upload NAV_WAYPOINTs (NED, acceptance radius 0.5 m) with the MISSION_INT protocol;
        the MISSION_ACK result."""
        items = []
        for seq, ned in enumerate(waypoints):
            lat, lon, alt = to_global(HOME, ned)
            items.append(self.mav.mission_item_int_encode(
                sysid, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                0.0, 0.5, 0.0, math.nan, round(lat * 1e7), round(lon * 1e7), alt - HOME[2], 0,
            ))  # fmt: skip
        for _ in range(5):
            mark = self.mark()
            self.send(sysid, self.mav.mission_count_encode(sysid, 1, len(items), 0))
            end = time.monotonic() + 3.0
            sent = -1
            while time.monotonic() < end:
                acks = self.since(mark, sysid, "MISSION_ACK")
                if acks:
                    return acks[-1].type
                reqs = self.since(mark, sysid, "MISSION_REQUEST_INT")
                if reqs and reqs[-1].seq != sent:
                    sent = reqs[-1].seq
                    self.send(sysid, items[sent])
                time.sleep(0.02)
        pytest.fail(f"vehicle {sysid} did not complete the mission upload")

    def positions(self) -> dict[int, tuple[float, float, float]]:
        with self.lock:
            return dict(self.pos)


async def _mavsdk_master(port: int) -> dict:
    """MAVSDK on the Master's developer-API port: Hold, upload, start, progress to the end."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

    async def until(factory, pred, timeout):
        async def take():
            async for item in factory():
                if pred(item):
                    return item

        return await asyncio.wait_for(take(), timeout)

    out = {}
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=20)
        assert system is not None, "MAVSDK found no autopilot"
        tel, action, mission = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
        await action.hold()
        await until(tel.subscribe_flight_mode, lambda f: f == FlightMode.HOLD, 10)
        lat, lon, alt = to_global(HOME, WAYPOINT)
        item = MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt - HOME[2],
                           speed_m_s=1.5, is_fly_through=False, acceptance_radius_m=0.5)  # fmt: skip
        await mission.upload_mission(MissionPlan([item]))
        await mission.start_mission()
        out["mode"] = await until(tel.subscribe_flight_mode, lambda f: f == FlightMode.MISSION, 10)
        progress = await until(mission.subscribe_mission_progress,
                               lambda p: p.total > 0 and p.current == p.total, 90)  # fmt: skip
        out["progress"] = (progress.current, progress.total)
        out["finished"] = await mission.is_mission_finished()
        out["position"] = await first_item(tel.subscribe_position_velocity_ned(), 5)
    return out


def _close(p, q) -> float:
    return math.dist(p, q)


def _centre(pos: dict) -> tuple[float, ...]:
    return tuple(sum(p[k] for p in pos.values()) / len(pos) for k in range(3))


def test_a_mission_started_on_the_master_moves_the_formation_one_on_a_teammate_moves_it_alone(
    tmp_path,
):
    try:
        mavsdk_module()  # required under CI
        use_mavsdk = True
    except pytest.skip.Exception:
        use_mavsdk = False  # outside CI without MAVSDK: the same session with raw pymavlink
    gcs_port, bind, api = free_udp_port(), free_udp_block(4), free_udp_block(4)
    out = tmp_path / "run"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    gcs = Gcs(gcs_port, bind)
    proc = subprocess.Popen(
        [sys.executable, "-m", "refswarm", "run", "quadrotor-formation", "--quiet", "--out",
         str(out), "--mavlink", "--duration", "300", "--mavlink-api-base", str(api),
         "--mavlink-gcs-port", str(gcs_port), "--mavlink-bind-base", str(bind)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        _fly(gcs, api if use_mavsdk else None)
    finally:
        gcs.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            _, stderr = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            _, stderr = proc.communicate()
            pytest.fail("the run did not stop on SIGTERM")
        end = time.monotonic() + 5
        while time.monotonic() < end:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.1)
        else:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("a process of the run outlived it")
    assert proc.returncode == 130 and "Traceback" not in stderr, stderr
    _check_run(out)


def _fly(gcs: Gcs, mavsdk_port: int | None) -> None:
    # airborne: every vehicle above 5 m (they take off with the team reference)
    gcs.wait(lambda: len(p := gcs.positions()) == 4 and all(v[2] < -5.0 for v in p.values()),
             90, "four vehicles in the air")  # fmt: skip
    # 1. Hold, upload: no decision; start: the route decision
    mark = gcs.mark()
    if mavsdk_port is not None:
        res = asyncio.run(asyncio.wait_for(_mavsdk_master(mavsdk_port), 150))
        assert res["progress"][0] == res["progress"][1] > 0 and res["finished"], res
    else:
        assert gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4, 3) == M.MAV_RESULT_ACCEPTED  # Hold
        assert gcs.upload(1, [WAYPOINT]) == M.MAV_MISSION_ACCEPTED
        assert gcs.command(1, M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    # 2. the Master reports the team's progress: the waypoint current, then reached
    gcs.wait(lambda: gcs.since(mark, 1, "MISSION_ITEM_REACHED"), 60, "the team at the waypoint")
    current = gcs.since(mark, 1, "MISSION_CURRENT")
    assert current and current[-1].seq == current[-1].total - 1  # the last item

    def at_waypoint():
        pos = gcs.positions()
        ok = all(_close(p, WAYPOINT) < TOL_VEHICLE for p in pos.values())
        return pos if ok and _close(_centre(pos), WAYPOINT) < TOL_CENTRE else None

    team = gcs.wait(at_waypoint, 30, "every vehicle at its offset waypoint")
    # 3. a mission for vehicle 2 alone: 5 m out from the team's centre, level
    c, p2 = _centre(team), team[2]
    dx, dy = p2[0] - c[0], p2[1] - c[1]
    r = math.hypot(dx, dy)
    own = (p2[0] + 5.0 * dx / r, p2[1] + 5.0 * dy / r, p2[2])
    mark = gcs.mark()
    assert gcs.upload(2, [own]) == M.MAV_MISSION_ACCEPTED
    gcs.wait(lambda: gcs.since(mark, 2, "MISSION_ITEM_REACHED"), 30, "vehicle 2 at its waypoint")
    gcs.wait(lambda: _close(gcs.positions()[2], own) < 0.5, 15, "vehicle 2 settled")
    pos = gcs.positions()
    for i in (1, 3, 4):  # the teammates stayed at their offset waypoints
        assert _close(pos[i], WAYPOINT) < TOL_VEHICLE, (i, pos[i])
    assert not gcs.since(mark, 1, "MISSION_ITEM_REACHED")  # the Master's mission is done
    print(f"team at the waypoint: centre {_close(_centre(team), WAYPOINT):.2f} m off, vehicles "
          f"{max(_close(p, WAYPOINT) for p in team.values()):.2f} m at most; vehicle 2 flew "
          f"{_close(p2, own):.1f} m alone")  # fmt: skip


def _check_run(out: Path) -> None:
    decisions = json.loads((out / "decisions.json").read_text())["decisions"]
    routes = [d for d in decisions if d["route"] is not None]
    assert len(routes) == 1, routes  # the upload in Hold decided nothing; vehicle 2's neither
    r = routes[0]
    assert r["task"] == 0 and r["issuer"] == 1 and r["vehicles"] == []
    north, east, down = WAYPOINT
    assert r["route"] == [pytest.approx([north, east, -down], abs=1e-2)]  # team frame, z up
    assert sorted(r["applied"]) == ["1", "2", "3", "4"]  # every vehicle applied it
    score = json.loads((out / "score.json").read_text())
    m = score["metrics"]
    assert m["replica_divergence_max_m"] == 0.0  # every replica bit-identical
    assert m["min_separation_m"] >= 0.5 and m["collisions"] == 0
    logs = {i: (out / "logs" / f"vehicle-{i}.log").read_text() for i in (1, 2, 3, 4)}
    summaries = {}
    for i, text in logs.items():
        line = [x for x in text.splitlines() if x.startswith(f"refswarm vehicle {i}: MAVLink ")]
        summaries[i] = json.loads(line[0].split(" MAVLink ", 1)[1])
    assert summaries[1]["team_routes"] == 1 and summaries[1]["mode"] == "mission"
    assert all(summaries[i]["team_routes"] == 0 for i in (2, 3, 4))
