"""Setpoint streamer: rate bounds, the ArduPilot GUIDED sequence, CLI input errors, Ctrl-C."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
from udp_helpers import ROOT

from refswarm.comms.mavlink.endpoint import Target
from refswarm.comms.mavlink.protocol import DatagramParser, new_mav, pack
from refswarm.comms.setpoint_streamer import SetpointLink, SetpointStreamer


def test_rate_is_never_below_20_hz_and_px4_prestream_exceeds_1_s():
    link = SetpointLink("udpout:127.0.0.1:9", 1, lambda t: Target((0.0, 0.0, -5.0)))
    try:
        with pytest.raises(ValueError, match="20"):
            SetpointStreamer([link], rate_hz=19.0)
    finally:
        link.close()
    with pytest.raises(ValueError, match="more than 1 s"):
        SetpointLink("udpout:127.0.0.1:9", 1, lambda t: Target((0, 0, 0)), prestream=0.8)
    with pytest.raises(ValueError):
        SetpointLink("tcp:127.0.0.1:9", 1, lambda t: Target((0, 0, 0)))


def test_ardupilot_guided_sequence_on_the_wire():
    """No ArduPilot here: a pymavlink socket records what the streamer sends and ACKs it."""
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(0.05)
    port = vehicle.getsockname()[1]
    mav, sink = new_mav(3, 1)
    parser = DatagramParser(new_mav(3, 1)[0])
    log: list[tuple[float, object]] = []
    stop = threading.Event()

    def play():
        while not stop.is_set():
            try:
                data, addr = vehicle.recvfrom(4096)
            except TimeoutError:
                continue
            for m in parser.parse(data):
                log.append((time.monotonic(), m))
                if m.get_type() == "COMMAND_LONG":
                    ack = mav.command_ack_encode(m.command, 0, 0, 0, 200, 191)
                    vehicle.sendto(pack(mav, sink, ack), addr)

    th = threading.Thread(target=play, daemon=True)
    th.start()
    link = SetpointLink(
        f"udpout:127.0.0.1:{port}", 3, lambda t: Target((1.0, 2.0, -5.0), yaw=0.25),
        autopilot="ardupilot", takeoff_altitude=5.0,
    )  # fmt: skip
    try:
        report = SetpointStreamer([link], rate_hz=25.0).run(2.2)
    finally:
        stop.set()
        th.join(2)
        link.close()
        vehicle.close()
    assert report.links[0].phase == "active"
    cmds = [(t, m) for t, m in log if m.get_type() == "COMMAND_LONG"]
    assert [m.command for _, m in cmds] == [176, 400, 22]
    mode = cmds[0][1]
    assert (mode.param1, mode.param2) == (1.0, 4.0)  # custom mode GUIDED
    assert cmds[1][1].param1 == 1.0 and cmds[2][1].param7 == 5.0
    sps = [(t, m) for t, m in log if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert cmds[0][0] - sps[0][0] > 1.0  # streamed for more than 1 s first
    assert all(m.target_system == 3 and m.type_mask == 2048 for _, m in sps)
    assert (sps[0][1].x, sps[0][1].y, sps[0][1].z, sps[0][1].yaw) == (1.0, 2.0, -5.0, 0.25)
    assert any(m.get_type() == "HEARTBEAT" for _, m in log)


def _cli(*args, timeout=20):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return subprocess.run(
        [sys.executable, "-m", "refswarm", *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


@pytest.mark.parametrize(
    "args",
    [
        ["sitl", "--id", "0"],
        ["sitl", "--start", "1,2"],
        ["sitl", "--start", "nan,0,0"],
        ["sitl", "--bind", "127.0.0.1:notaport"],
        ["stream", "--rate", "10", "--duration", "0.1"],
        ["stream", "--url", "tcp:1.2.3.4:5", "--duration", "0.1"],
    ],
)
def test_bad_input_is_one_line_exit_2(args):
    run = _cli(*args)
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1


def test_stream_with_no_vehicle_fails_cleanly():
    run = _cli("stream", "--url", "udpin:127.0.0.1:0", "--duration", "0.3")
    assert run.returncode == 1 and "no vehicle heard" in run.stdout


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sitl_exits_cleanly_on_ctrl_c_and_sigterm(sitl_factory, sig):
    sitl = sitl_factory(["--bind", "127.0.0.1:0", "--api-port", "0", "--gcs-port", "0"])
    time.sleep(0.5)
    sitl.proc.send_signal(sig)
    out, err = sitl.proc.communicate(timeout=5)
    assert sitl.proc.returncode == 0
    assert "Traceback" not in err and err.strip() == ""
    assert '"stopped_by": "signal"' in out
