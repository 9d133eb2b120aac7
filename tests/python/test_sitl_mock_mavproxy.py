"""MAVProxy connects to a sitl_mock vehicle, shows its mode, changes it and arms it.

MAVProxy runs as a subprocess with its console on a pipe (commands typed on stdin, output read
from stdout); a second client (pymavlink) checks the result in the vehicle's own heartbeat.
"""
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from conftest import deadline


def mavproxy_exe() -> str:
    here = Path(sys.executable).parent / "mavproxy.py"
    exe = str(here) if here.exists() else shutil.which("mavproxy.py")
    if exe is None:
        pytest.fail("mavproxy.py not found: pip install -r tests/python/requirements.txt")
    return exe


class MavProxy:
    def __init__(self, port: int, cwd: Path):
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            [sys.executable, mavproxy_exe(), f"--master=udpout:127.0.0.1:{port}", "--source-system=250",
             "--nowait", "--default-modules=link,param,mode,arm,cmdlong,misc"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    def type(self, command: str):
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def wait_output(self, text: str, timeout_s: float = 20.0):
        end = deadline(timeout_s)
        while time.monotonic() < end:
            if any(text in l for l in self.lines):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy never printed {text!r}; output:\n{''.join(self.lines)}")

    def stop(self):
        if self.proc.poll() is None:
            try:
                self.type("exit")
                self.proc.wait(timeout=10)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(timeout=10)


# MAVProxy 1.8.75's `mode NAME` is broken for PX4 (it hands pymavlink's (base, main, sub) tuple
# to COMMAND_LONG and fails with "required argument is not a float"), so for PX4 the mode is
# changed with MAVProxy's generic `long` command: DO_SET_MODE, custom mode enabled, main mode 3.
@pytest.mark.parametrize("autopilot,boot_mode,mode_cmd,new_mode,new_custom", [
    ("ardupilot", "STABILIZE", "mode guided", "GUIDED", 4),
    ("px4", "LOITER", "long DO_SET_MODE 1 3 0", "POSCTL", 3 << 16),
])
def test_mavproxy_shows_mode_changes_it_and_arms(sitl, tmp_path, autopilot, boot_mode, mode_cmd, new_mode,
                                                 new_custom):
    s = sitl(1, autopilot)
    mp = MavProxy(s.port(1), tmp_path)
    try:
        mp.wait_output("Detected vehicle 1:1")
        mp.wait_output(f"Mode {boot_mode}")
        mp.type(mode_cmd)
        mp.wait_output(f"Mode {new_mode}")
        mp.type("arm throttle")
        mp.wait_output("ARMED")
        # Check with an independent client that the vehicle really is armed in the new mode.
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{s.port(1)}", source_system=254)
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        end = deadline(10)
        hb = None
        while time.monotonic() < end:
            hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if hb and hb.get_srcSystem() == 1:
                break
        assert hb is not None, "no heartbeat for the checking client"
        assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == new_custom
        assert mavutil.mode_string_v10(hb) == new_mode
    finally:
        mp.stop()
