"""SITL vehicle processes under fuzzing, signing, MAVProxy routing and the setpoint streamer."""

from __future__ import annotations

import json
import math
import os
import random
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from udp_helpers import ROOT, free_udp_block, free_udp_port, installed_script, mavproxy_script

from refswarm.comms.mavlink.protocol import (
    MASK_POSITION,
    DatagramParser,
    enable_signing,
    mavlink,
    new_mav,
    pack,
    signing_key,
)


class Client:
    """pymavlink on a UDP socket bound where the vehicle sends (its developer-API port)."""

    def __init__(self, port: int, key: bytes | None = None, sysid: int = 245) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.mav, self.sink = new_mav(sysid, 190)
        rx = new_mav(sysid, 190)[0]
        if key is not None:
            enable_signing(self.mav, key)
            enable_signing(rx, key)  # refuse anything the vehicle did not sign
        self.parser = DatagramParser(rx)
        self.vehicle = None

    def send(self, msg, to=None) -> None:
        self.sock.sendto(pack(self.mav, self.sink, msg), to or self.vehicle)

    def collect(self, seconds: float, until=None):
        out = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data, addr = self.sock.recvfrom(4096)
            except TimeoutError:
                continue
            self.vehicle = self.vehicle or addr
            msgs = self.parser.parse(data)
            out.extend(msgs)
            if until is not None and any(until(m) for m in msgs):
                break
        return out

    def close(self) -> None:
        self.sock.close()


def _summary(sitl) -> dict:
    line = [ln for ln in sitl.stdout.splitlines() if ln.startswith("refswarm sitl: {")][-1]
    return json.loads(line.split(": ", 1)[1])


def _ack(msgs, command):
    return [m.result for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == command]


def _request_version(cl: Client):
    cl.send(cl.mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))
    return cl.collect(1.5, until=lambda m: m.get_type() == "AUTOPILOT_VERSION")


def _udp_socket(port: int) -> tuple[int, int]:
    """(bytes waiting, datagrams dropped for lack of room) of the UDP socket bound to
    ``port`` on this host, from /proc/net/udp (Linux); (0, 0) if not found."""
    try:
        lines = open("/proc/net/udp").read().splitlines()[1:]
    except OSError:
        return 0, 0
    for line in lines:
        cols = line.split()
        if int(cols[1].split(":")[1], 16) == port:
            return int(cols[4].split(":")[1], 16), int(cols[-1])
    return 0, 0


def _kernel_drops(addr: tuple[str, int]) -> int:
    """Datagrams the kernel dropped at the UDP socket bound to ``addr`` (/proc/net/udp)."""
    ip, port = addr
    local = "".join(f"{int(b):02X}" for b in reversed(ip.split("."))) + f":{port:04X}"
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        f = line.split()
        if f[1] == local:
            return int(f[-1])
    raise AssertionError(f"no UDP socket bound to {addr}")


def _garbage(rng: random.Random, valid: bytes) -> bytes:
    kind = rng.randrange(5)
    if kind == 0:  # random bytes
        return rng.randbytes(rng.randrange(1, 300))
    if kind == 1:  # a valid packet cut short
        return valid[: rng.randrange(1, len(valid))]
    if kind == 2:  # one flipped bit
        b = bytearray(valid)
        i = rng.randrange(len(b))
        b[i] ^= 1 << rng.randrange(8)
        return bytes(b)
    if kind == 3:  # MAVLink 2 magic + random header (unknown ids, bad lengths)
        return b"\xfd" + rng.randbytes(rng.randrange(2, 280))
    return valid[: rng.randrange(1, len(valid))] + valid  # truncated then a full packet


def test_fuzzing_and_nan_setpoints_leave_the_vehicle_running(sitl_factory, tmp_path):
    port = free_udp_port()
    cl = Client(port)
    tlog = tmp_path / "v1.tlog"
    try:
        sitl = sitl_factory(
            ["--bind", "127.0.0.1:0", "--api-port", str(port), "--gcs-port", "0",
             "--tlog", str(tlog), "--duration", "40"]
        )  # fmt: skip
        cl.collect(0.5)
        assert 0 in _ack(_request_version(cl), 512)  # valid traffic before
        rng = random.Random(6)
        valid = pack(
            cl.mav, cl.sink,
            cl.mav.set_position_target_local_ned_encode(
                0, 1, 1, 1, MASK_POSITION, 1, 2, -10, 0, 0, 0, 0, 0, 0, 0, 0),
        )  # fmt: skip
        n_fuzz, n_nan = 10_000, 25
        for k in range(n_fuzz):
            cl.sock.sendto(_garbage(rng, valid), cl.vehicle)
            if k % 50 == 49:
                time.sleep(0.002)  # about 20 000/s: mostly within the kernel's receive buffer
        # wait (generously) until the vehicle has read its backlog: what it could not hold is
        # counted by the kernel as dropped
        end = time.monotonic() + 60.0
        while _udp_socket(cl.vehicle[1])[0] > 0 and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(0.2)
        for _ in range(n_nan):
            nan = cl.mav.set_position_target_local_ned_encode(
                0, 1, 1, 1, MASK_POSITION, math.nan, 0, -10, 0, 0, 0, 0, 0, 0, 0, 0
            )
            cl.send(nan)
            time.sleep(0.002)
        msgs = cl.collect(1.0)
        assert sitl.proc.poll() is None, "the vehicle died"
        texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
        assert any("NaN" in t for t in texts)
        # valid traffic after: a command, a setpoint stream and OFFBOARD are still handled
        assert 0 in _ack(_request_version(cl), 512)
        for _ in range(10):
            cl.sock.sendto(
                pack(cl.mav, cl.sink, cl.mav.set_position_target_local_ned_encode(
                    0, 1, 1, 1, MASK_POSITION, 1, 2, -10, 0, 0, 0, 0, 0, 0, 0, 0)),
                cl.vehicle,
            )  # fmt: skip
            time.sleep(0.02)
        cl.send(cl.mav.command_long_encode(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0))
        assert _ack(cl.collect(1.0, until=lambda m: m.get_type() == "COMMAND_ACK"), 176) == [0]
        drops = _kernel_drops(cl.vehicle)  # what the kernel dropped of the burst
    finally:
        cl.close()
    assert sitl.stop() == 0
    assert "Traceback" not in sitl.stderr and sitl.stderr.strip() == ""
    s = _summary(sitl)
    # Exact accounting, whatever the load: every datagram sent (2 version requests, the
    # burst, the NaN setpoints, 10 setpoints, 1 command) was read by the endpoint or dropped
    # by the kernel (the endpoint drains its socket once per 5 ms control step; a busy
    # machine drops more of the burst, a faster one fewer).  Measured: 0 dropped, and 5 with
    # a CPU hog on both cores.
    sent = 2 + n_fuzz + n_nan + 10 + 1
    print(f"burst: {s['datagrams']} read, {drops} dropped by the kernel of {sent} sent")
    assert s["datagrams"] + drops == sent
    assert drops <= 0.5 * n_fuzz  # the fuzzing did reach the parser
    received = n_fuzz - drops  # of the burst (the paced traffic is not dropped)
    assert s["bad"] >= 0.8 * received
    # the fifth kind ends with a full valid packet: each was parsed and accepted on its own
    assert s["rejected"] == n_nan
    assert s["setpoints"] >= 10 + received // 5 * 0.7
    # the .tlog is readable by pymavlink's mavlogdump.py
    dump = installed_script("mavlogdump.py", "pymavlink")  # pymavlink: a hard dependency
    assert dump is not None
    out = subprocess.run(
        [sys.executable, dump, "--types", "COMMAND_ACK,AUTOPILOT_VERSION", str(tlog)],
        capture_output=True, text=True, timeout=30,
        env={k: v for k, v in os.environ.items() if k != "MAVLINK20"},  # as a user runs it
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("COMMAND_ACK") >= 3 and "AUTOPILOT_VERSION" in out.stdout


def test_signing_refuses_unsigned_commands_and_accepts_signed(sitl_factory):
    key_text = "refswarm test passphrase"
    key = signing_key(key_text)
    port = free_udp_port()
    plain = Client(port)
    try:
        sitl = sitl_factory(
            ["--bind", "127.0.0.1:0", "--api-port", str(port), "--gcs-port", "0",
             "--mavlink-key", key_text, "--duration", "30"]
        )  # fmt: skip
        plain.collect(0.5)
        hold = (1, 1, 176, 0, 1, 3, 0, 0, 0, 0, 0)  # POSCTL
        plain.send(plain.mav.command_long_encode(*hold))
        msgs = plain.collect(1.0)
        assert _ack(msgs, 176) == [], "an unsigned command was acknowledged"
        hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
        assert hb and all(m.custom_mode == (4 << 16 | 3 << 24) for m in hb)  # still HOLD
        # everything the vehicle sends carries a signature (this client cannot check it)
        assert all(m.get_header().incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED for m in msgs)
        vehicle = plain.vehicle
    finally:
        plain.close()
    wrong = Client(port, key=signing_key("wrong key"))
    try:
        wrong.vehicle = vehicle
        wrong.send(wrong.mav.command_long_encode(*hold))
        assert _ack(wrong.collect(0.8), 176) == []
    finally:
        wrong.close()
    signed = Client(port, key=key)
    try:
        signed.vehicle = vehicle
        signed.send(signed.mav.command_long_encode(*hold))
        msgs = signed.collect(1.5, until=lambda m: m.get_type() == "COMMAND_ACK")
        assert _ack(msgs, 176) == [0]
        assert all(m.get_signed() for m in msgs)  # verified with the key
        hb = signed.collect(1.5, until=lambda m: m.get_type() == "HEARTBEAT")
        assert [m.custom_mode for m in hb if m.get_type() == "HEARTBEAT"][-1] == 3 << 16
    finally:
        signed.close()
    assert sitl.stop() == 0
    s = _summary(sitl)
    assert s["unsigned_refused"] >= 2 and s["commands"] == 1 and s["mode"] == "posctl"


def test_mavproxy_routes_four_vehicles_and_commands_one(sitl_factory, tmp_path):
    mavproxy = mavproxy_script()  # required under CI, a truthful skip elsewhere
    gcs, out = free_udp_port(), free_udp_port()
    api = free_udp_block(4)
    listener = Client(out, sysid=250)
    proc = None
    try:
        for i in range(1, 5):
            sitl_factory(
                ["--id", str(i), "--bind", "127.0.0.1:0", "--api-port", str(api + i - 1),
                 "--gcs-port", str(gcs), "--start", f"0,{2 * i},-10", "--duration", "40"]
            )  # fmt: skip
        proc = subprocess.Popen(
            [sys.executable, mavproxy, f"--master=udpin:127.0.0.1:{gcs}",
             f"--out=udpout:127.0.0.1:{out}", f"--state-basedir={tmp_path}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.PIPE,
            text=True, env=dict(os.environ, MAVLINK20="1"),
        )  # fmt: skip
        seen: dict[int, object] = {}
        end = time.monotonic() + 20.0
        while time.monotonic() < end and len(seen) < 4:
            for m in listener.collect(0.2):
                if m.get_type() == "LOCAL_POSITION_NED":
                    seen[m.get_srcSystem()] = m
        assert sorted(seen) == [1, 2, 3, 4]
        # each system's telemetry is its own vehicle's (start east = 2 i)
        for i, m in seen.items():
            assert m.y == pytest.approx(2 * i, abs=0.05) and m.z == pytest.approx(-10, abs=0.05)
        # command vehicle 3 through MAVProxy: PX4 Position mode by DO_SET_MODE (all hold first).
        # (MAVProxy 1.8's own "mode LOITER" fails for PX4: it passes pymavlink's mode tuple
        # where a float is expected; "long DO_SET_MODE" sends the same COMMAND_LONG.)
        proc.stdin.write("vehicle 3\nlong DO_SET_MODE 1 3 0\n")
        proc.stdin.flush()
        modes: dict[int, int] = {}
        end = time.monotonic() + 8.0
        while time.monotonic() < end and modes.get(3) != (3 << 16):
            for m in listener.collect(0.2):
                if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                    modes[m.get_srcSystem()] = m.custom_mode
        assert modes.get(3) == 3 << 16  # vehicle 3 in POSCTL
        for m in listener.collect(1.5):  # a heartbeat period more of every vehicle
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                modes[m.get_srcSystem()] = m.custom_mode
        others = {i: modes.get(i) for i in (1, 2, 4)}
        assert all(v == 4 << 16 | 3 << 24 for v in others.values()), others  # the others hold
    finally:
        listener.close()
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)


def test_streamer_drives_two_vehicles_through_offboard_at_the_requested_rate(
    sitl_factory, tmp_path
):
    base = free_udp_block(2)
    sitls = []
    for i in (1, 2):
        sitls.append(
            sitl_factory(
                [
                    "--id",
                    str(i),
                    "--bind",
                    "127.0.0.1:0",
                    "--api-port",
                    str(base + i - 1),
                    "--gcs-port",
                    "0",
                    "--start",
                    f"0,{2 * i},-10",
                    "--tlog",
                    str(tmp_path / f"v{i}.tlog"),
                    "--truth",
                    str(tmp_path / f"v{i}.csv"),
                    "--duration",
                    "40",
                ]
            )  # fmt: skip
        )
    rate = 40.0
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    run = subprocess.run(
        [sys.executable, "-m", "refswarm", "stream", "--url", "udpin:127.0.0.1:{port}",
         "--base-port", str(base), "--ids", "1", "2", "--setpoint", "1.5,2,-11,0.5",
         "--spacing", "0,2,0", "--rate", str(rate), "--duration", "6"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.count(": active") == 2, run.stdout
    assert "offboard=True, armed=True" in run.stdout
    time.sleep(1.4)  # the stream has stopped: offboard loss after 1 s
    for s in sitls:
        assert s.stop() == 0
    from pymavlink import mavutil

    for i in (1, 2):
        log = mavutil.mavlink_connection(str(tmp_path / f"v{i}.tlog"))
        times, modes = [], []
        while (
            m := log.recv_match(type=["SET_POSITION_TARGET_LOCAL_NED", "HEARTBEAT"])
        ) is not None:
            if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and m.get_srcSystem() == 200:
                times.append(m._timestamp)
                assert m.type_mask == 2048 and m.target_system == i
            elif m.get_type() == "HEARTBEAT" and m.get_srcSystem() == i:
                modes.append(m.custom_mode >> 16 & 0xFF)
        # rate measured at the vehicle, over the steady part of the stream
        span = times[-1] - times[0]
        achieved = (len(times) - 1) / span
        assert achieved == pytest.approx(rate, rel=0.02), achieved
        print(f"vehicle {i}: {len(times)} setpoints at {achieved:.3f} Hz (asked {rate:g})")
        assert 6 in modes  # OFFBOARD reported
        final = open(tmp_path / f"v{i}.csv").read().splitlines()[-1].split(",")
        pos = tuple(float(v) for v in final[2:5])
        assert math.dist(pos, (1.5, 2 + 2 * (i - 1), -11)) < 0.6  # flying to the streamed point
        assert final[-1] == "hold"  # stream stopped at the end: loss -> hold
