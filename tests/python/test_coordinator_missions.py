"""A ground station (pymavlink) against `aviary coordinator`'s GCS endpoint, as an operator's
script would talk to it: upload a mission, download it equal, a bad mission refused with the old
one kept, the mission kept across a SIGKILL and restart, MISSION_START / DO_PAUSE_CONTINUE acks,
and a QGC WPL 110 file loaded with MAVProxy's `wp load` and listed back with `wp list`.

The coordinator runs with one configured UAV that never flies: the mission protocol needs none.
"""
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from conftest import aviary_bin, deadline, free_udp_base

COORD = 250
ORIGIN = (47.397742, 8.545594, 488.0)
MAV = mavutil.mavlink


def fleet_file(tmp_path: Path, gcs_port: int) -> Path:
    base = free_udp_base(2)
    p = tmp_path / "fleet.toml"
    p.write_text(f"""
[fleet]
origin_lat_deg = {ORIGIN[0]}
origin_lon_deg = {ORIGIN[1]}
origin_alt_m = {ORIGIN[2]}
[swarm]
coordinator_addr = "127.0.0.1:{base}"
[barrier]
center = [0.0, 0.0, 5.0]
size = [6.0, 12.0, 0.0]
[gcs]
link = "udpin:127.0.0.1:{gcs_port}"
mission_file = "{tmp_path / 'mission.waypoints'}"
[[uav]]
id = 1
link = "udpout:127.0.0.1:14540"
swarm_addr = "127.0.0.1:{base + 1}"
""")
    return p


class Coordinator:
    def __init__(self, fleet: Path):
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            [str(aviary_bin()), "coordinator", "--config", str(fleet)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env={**os.environ, "RUST_LOG": "info"},
        )
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    def kill(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(timeout=10)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()


def connect(port: int):
    """A GCS link to the coordinator; returns once its heartbeat is heard."""
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    end = deadline(20)
    while time.monotonic() < end:
        m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.get_srcSystem() == COORD:
            assert hb.type == MAV.MAV_TYPE_QUADROTOR
            return m
    raise AssertionError("no heartbeat from the coordinator")


def recv(m, types, timeout_s=10.0):
    end = deadline(timeout_s)
    while time.monotonic() < end:
        msg = m.recv_match(type=types, blocking=True, timeout=0.5)
        if msg is not None and msg.get_srcSystem() == COORD:
            return msg
    raise AssertionError(f"no {types} from the coordinator")


def item(seq, north_m, east_m, alt_m, command=MAV.MAV_CMD_NAV_WAYPOINT, frame=MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
         p2=0.0):
    lat = ORIGIN[0] + north_m / 111_195.0
    lon = ORIGIN[1] + east_m / (111_195.0 * 0.6772)
    return dict(seq=seq, frame=frame, command=command, current=0, autocontinue=1, param1=0.0, param2=p2,
                param3=0.0, param4=0.0, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=float(alt_m))


def good_mission():
    return [
        item(0, 0, 0, 0),
        item(1, 0, 20, 10),
        item(2, 0, 0, 0, command=MAV.MAV_CMD_DO_CHANGE_SPEED, frame=MAV.MAV_FRAME_MISSION, p2=2.0),
        item(3, 30, 20, 12),
        item(4, 0, 0, 0, command=MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=MAV.MAV_FRAME_MISSION),
    ]


def upload(m, items) -> int:
    m.mav.mission_count_send(COORD, 1, len(items))
    while True:
        msg = recv(m, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"])
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        it = items[msg.seq]
        m.mav.mission_item_int_send(COORD, 1, it["seq"], it["frame"], it["command"], it["current"],
                                    it["autocontinue"], it["param1"], it["param2"], it["param3"], it["param4"],
                                    it["x"], it["y"], it["z"])


def download(m):
    m.mav.mission_request_list_send(COORD, 1)
    count = recv(m, ["MISSION_COUNT"]).count
    out = []
    for seq in range(count):
        m.mav.mission_request_int_send(COORD, 1, seq)
        msg = recv(m, ["MISSION_ITEM_INT"])
        assert msg.seq == seq
        out.append(dict(seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
                        autocontinue=msg.autocontinue, param1=msg.param1, param2=msg.param2, param3=msg.param3,
                        param4=msg.param4, x=msg.x, y=msg.y, z=msg.z))
    m.mav.mission_ack_send(COORD, 1, MAV.MAV_MISSION_ACCEPTED)
    return out


def command(m, cmd, p1=0.0) -> int:
    m.mav.command_long_send(COORD, 1, cmd, 0, p1, 0, 0, 0, 0, 0, 0)
    end = deadline(10)
    while time.monotonic() < end:
        ack = recv(m, ["COMMAND_ACK"])
        if ack.command == cmd:
            return ack.result
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


def test_upload_download_refusal_restart_and_commands(tmp_path):
    port = free_udp_base(1)
    fleet = fleet_file(tmp_path, port)
    c = Coordinator(fleet)
    try:
        m = connect(port)
        good = good_mission()
        assert upload(m, good) == MAV.MAV_MISSION_ACCEPTED
        assert download(m) == good
        text = (tmp_path / "mission.waypoints").read_text()
        assert text.startswith("QGC WPL 110\n")
        # Refused: an unsupported command, a frame it does not fly, a latitude out of range.
        bad = good_mission()
        bad[3]["command"] = MAV.MAV_CMD_NAV_LOITER_TIME
        assert upload(m, bad) == MAV.MAV_MISSION_UNSUPPORTED
        bad = good_mission()
        bad[1]["frame"] = MAV.MAV_FRAME_LOCAL_NED
        assert upload(m, bad) == MAV.MAV_MISSION_UNSUPPORTED_FRAME
        bad = good_mission()
        bad[3]["x"] = 950_000_000
        assert upload(m, bad) == MAV.MAV_MISSION_INVALID_PARAM5_X
        assert download(m) == good
        # No UAV is flying: the barrier has not started, so there is nothing to pause.
        assert command(m, MAV.MAV_CMD_MISSION_START) == MAV.MAV_RESULT_ACCEPTED
        assert command(m, MAV.MAV_CMD_DO_PAUSE_CONTINUE, 0) == MAV.MAV_RESULT_DENIED
        assert command(m, MAV.MAV_CMD_DO_PAUSE_CONTINUE, 1) == MAV.MAV_RESULT_ACCEPTED
        assert command(m, MAV.MAV_CMD_DO_SET_ROI) == MAV.MAV_RESULT_UNSUPPORTED
        # Killed without warning and started again: the mission is still there.
        c.kill()
        first = c
        c = Coordinator(fleet)
        m = connect(port)
        assert download(m) == good
        m.mav.mission_clear_all_send(COORD, 1)
        assert recv(m, ["MISSION_ACK"]).type == MAV.MAV_MISSION_ACCEPTED
        assert download(m) == []
        assert command(m, MAV.MAV_CMD_MISSION_START) == MAV.MAV_RESULT_DENIED
    finally:
        c.stop()
    assert "mission refused" in "".join(first.lines)
    assert "saved mission loaded" in "".join(c.lines)


def mavproxy_exe() -> str:
    here = Path(sys.executable).parent / "mavproxy.py"
    if not here.exists():
        pytest.fail("mavproxy.py not found: pip install -r tests/python/requirements.txt")
    return str(here)


def test_mavproxy_wp_load_and_wp_list(tmp_path):
    """MAVProxy, as an operator runs it: `wp load` of a QGC WPL 110 file, `wp list` back."""
    port = free_udp_base(1)
    fleet = fleet_file(tmp_path, port)
    plan = tmp_path / "plan.waypoints"
    lat, lon, alt = ORIGIN
    plan.write_text(
        "QGC WPL 110\n"
        f"0\t1\t0\t16\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt:.6f}\t1\n"
        f"1\t0\t3\t16\t0\t0\t0\t0\t{lat + 0.0001:.8f}\t{lon:.8f}\t10.000000\t1\n"
        f"2\t0\t3\t16\t0\t0\t0\t0\t{lat + 0.0002:.8f}\t{lon + 0.0002:.8f}\t12.000000\t1\n"
        f"3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1\n")
    c = Coordinator(fleet)
    lines: list[str] = []
    mp = subprocess.Popen(
        [sys.executable, mavproxy_exe(), f"--master=udpout:127.0.0.1:{port}", "--source-system=255",
         f"--target-system={COORD}", "--nowait", "--default-modules=link,wp,cmdlong"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    threading.Thread(target=lambda: [lines.append(l) for l in mp.stdout], daemon=True).start()

    def wait_output(text, timeout_s=30.0):
        end = deadline(timeout_s)
        while time.monotonic() < end:
            if any(text in l for l in lines):
                return
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy never printed {text!r}:\n{''.join(lines)}")

    try:
        wait_output(f"Detected vehicle {COORD}:1")
        mp.stdin.write(f"wp load {plan}\n")
        mp.stdin.flush()
        wait_output("Sent all 4 waypoints")
        saved = (tmp_path / "mission.waypoints")
        end = deadline(10)
        while time.monotonic() < end and not saved.exists():
            time.sleep(0.05)
        rows = [l.split("\t") for l in saved.read_text().splitlines()[1:]]
        assert [(r[0], r[2], r[3]) for r in rows] == [("0", "0", "16"), ("1", "3", "16"), ("2", "3", "16"),
                                                     ("3", "3", "21")]
        mp.stdin.write("wp list\n")
        mp.stdin.flush()
        wait_output("Saved 4 waypoints")
    finally:
        if mp.poll() is None:
            mp.kill()
            mp.wait(timeout=10)
        c.stop()
