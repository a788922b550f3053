"""MAVProxy 1.8 headless against a real-time ``refswarm sitl``: parameters and waypoints.

MAVProxy is a real ground station: ``param fetch`` must complete with the full parameter
count, ``wp load`` must upload a QGC WPL 110 file (MISSION_ACK ACCEPTED), ``wp list`` must
download it back item by item.
"""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading
import time

from udp_helpers import free_udp_port, mavproxy_script

from refswarm.comms.mavlink.parameters import PARAMETERS

WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t22\t0\t0\t0\t0\t47.397742\t8.545594\t5.0\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.397800\t8.545594\t5.0\t1
3\t0\t3\t16\t0\t0\t0\t0\t47.397800\t8.545700\t6.0\t1
4\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1
"""


class Console:
    """MAVProxy's console: lines read on a thread, commands written to its stdin."""

    def __init__(self, args: list[str]) -> None:
        self.proc = subprocess.Popen(
            args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, env=dict(os.environ, MAVLINK20="1"),
        )  # fmt: skip
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def wait_for(self, text: str, timeout: float = 30.0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.seen.append(line)
            if text in line:
                return line
        raise AssertionError(f"MAVProxy never printed {text!r}: {''.join(self.seen[-20:])}")

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)


def test_mavproxy_param_fetch_wp_load_and_wp_list(sitl_factory, tmp_path):
    mavproxy = mavproxy_script()  # required under CI, a truthful skip elsewhere
    gcs = free_udp_port()
    sitl = sitl_factory(
        ["--bind", "127.0.0.1:0", "--api-port", "0", "--gcs-port", str(gcs), "--duration", "90"]
    )  # fmt: skip
    wpl = tmp_path / "mission.txt"
    wpl.write_text(WPL)
    con = Console([sys.executable, mavproxy, f"--master=udpin:127.0.0.1:{gcs}",
                   f"--state-basedir={tmp_path}"])  # fmt: skip
    try:
        con.wait_for("online system 1")
        con.send("param fetch")
        line = con.wait_for("Received")
        assert f"Received {len(PARAMETERS)} parameters" in line
        con.send(f"wp load {wpl}")
        con.wait_for("Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
        con.send("wp list")
        con.wait_for("Requesting 5 waypoints")
        items = [con.wait_for(" auto=1") for _ in range(5)]
        con.wait_for("Saved 5 waypoints")
    finally:
        con.close()
    commands = [int(line.split()[0]) for line in items]
    assert commands == [16, 22, 16, 16, 20]
    assert "47.3977999" in items[2] or "47.3978000" in items[2]
    assert sitl.stop() == 0 and "Traceback" not in sitl.stderr
