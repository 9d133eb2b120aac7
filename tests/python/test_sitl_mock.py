"""sitl_mock driven by pymavlink as a real PX4 / ArduPilot client would: several vehicles at once.

PX4: stream setpoints, OFFBOARD, arm, fly by acceleration, stop streaming, see the failsafe (HOLD).
ArduPilot: GUIDED, arm, takeoff, velocity setpoints, stop after GUID_TIMEOUT.
"""
import csv
import math
import time

import pytest
from pymavlink import mavutil

from conftest import deadline

SCALE = 5.0  # simulated seconds per wall second
STREAM_PERIOD_S = 0.02  # 50 Hz wall = 10 Hz simulated
ACCEL_ONLY = 0x0C3F
VELOCITY_ONLY = 0x0DC7
PX4_OFFBOARD = 6 << 16
PX4_LOITER = (4 << 16) | (3 << 24)


class Link:
    """One pymavlink connection to one vehicle, remembering the latest message of each type."""

    def __init__(self, port: int, sysid: int, key: bytes | None = None):
        self.m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        if key is not None:
            self.m.setup_signing(key, sign_outgoing=True)
        self.sysid = sysid
        self.last: dict[str, object] = {}
        self.texts: list[str] = []
        self.acks: list[object] = []
        self.setpoint = None  # (type_mask, (x, y, z), (vx, vy, vz), (ax, ay, az)) or None
        self.next_sp = 0.0
        self.sent_sp = 0

    def hello(self):
        self.m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def poll(self):
        now = time.monotonic()
        if self.setpoint is not None and now >= self.next_sp:
            mask, p, v, a = self.setpoint
            self.m.mav.set_position_target_local_ned_send(
                0, self.sysid, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, mask, *p, *v, *a, 0, 0)
            self.sent_sp += 1
            self.next_sp = now + STREAM_PERIOD_S
        while True:
            msg = self.m.recv_match(blocking=False)
            if msg is None:
                return
            if msg.get_srcSystem() != self.sysid:
                continue
            t = msg.get_type()
            self.last[t] = msg
            if t == "STATUSTEXT":
                self.texts.append(msg.text)
            elif t == "COMMAND_ACK":
                self.acks.append(msg)


def wait_all(links, cond, timeout_s, what):
    end = deadline(timeout_s)
    while time.monotonic() < end:
        for l in links:
            l.poll()
        if all(cond(l) for l in links):
            return
        time.sleep(0.003)
    raise AssertionError(f"timed out waiting for {what}: " + repr([l.last.get("HEARTBEAT") for l in links]))


def command(links, cmd, params, timeout_s=5.0):
    """COMMAND_LONG to every vehicle; returns the results, vehicle by vehicle."""
    for l in links:
        l.acks.clear()
        l.m.mav.command_long_send(l.sysid, 1, cmd, 0, *params)
    wait_all(links, lambda l: any(a.command == cmd for a in l.acks), timeout_s, f"ack of {cmd}")
    return [next(a.result for a in l.acks if a.command == cmd) for l in links]


def heartbeat(l):
    return l.last.get("HEARTBEAT")


def armed(l):
    hb = heartbeat(l)
    return hb is not None and bool(hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def lpos(l):
    return l.last.get("LOCAL_POSITION_NED")


def test_px4_offboard_acceleration_failsafe_three_vehicles(sitl, tmp_path):
    n = 3
    truth = tmp_path / "truth.csv"
    s = sitl(n, "px4", "--time-scale", str(SCALE), "--position-hz", "20", "--truth-csv", str(truth))
    links = [Link(s.port(i), i) for i in range(1, n + 1)]
    for l in links:
        l.hello()
    wait_all(links, lambda l: heartbeat(l) is not None, 10, "heartbeats")
    for l in links:
        hb = heartbeat(l)
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
        assert hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR
        assert hb.custom_mode == PX4_LOITER
        assert mavutil.mode_string_v10(hb) == "LOITER"

    offboard = (mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0, 0, 0, 0, 0)
    assert command(links, mavutil.mavlink.MAV_CMD_DO_SET_MODE, offboard) == \
        [mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED] * n, "OFFBOARD before any setpoint stream"

    for l in links:
        l.setpoint = (ACCEL_ONLY, (0, 0, 0), (0, 0, 0), (0, 0, 0))
    end = deadline(10)
    while True:
        results = command(links, mavutil.mavlink.MAV_CMD_DO_SET_MODE, offboard)
        if results == [mavutil.mavlink.MAV_RESULT_ACCEPTED] * n:
            break
        assert time.monotonic() < end, f"OFFBOARD never accepted: {results}"
    assert command(links, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0)) == \
        [mavutil.mavlink.MAV_RESULT_ACCEPTED] * n
    wait_all(links, lambda l: armed(l) and heartbeat(l).custom_mode == PX4_OFFBOARD, 10, "armed in OFFBOARD")
    assert all(mavutil.mode_string_v10(heartbeat(l)) == "OFFBOARD" for l in links)

    # Fly by acceleration: a PD loop to 4 m up, 2 m north of each vehicle's own origin.
    target = (2.0, 0.0, -4.0)

    def fly(l):
        p = lpos(l)
        if p is None:
            return False
        e = (target[0] - p.x, target[1] - p.y, target[2] - p.z)
        v = (p.vx, p.vy, p.vz)
        a = tuple(max(-3.0, min(3.0, 1.2 * e[k] - 2.0 * v[k])) for k in range(3))
        l.setpoint = (ACCEL_ONLY, (0, 0, 0), (0, 0, 0), a)
        return all(abs(x) < 0.3 for x in e) and math.sqrt(sum(x * x for x in v)) < 0.3

    wait_all(links, fly, 30, "reaching the target by acceleration")

    # Stop streaming: PX4 leaves OFFBOARD after COM_OF_LOSS_T (1 s simulated) and holds.
    t_stop = {l.sysid: lpos(l).time_boot_ms for l in links}
    for l in links:
        l.setpoint = None
    wait_all(links, lambda l: heartbeat(l).custom_mode == PX4_LOITER, 10, "failsafe to HOLD")
    for l in links:
        dt = (lpos(l).time_boot_ms - t_stop[l.sysid]) / 1000.0
        assert 0.8 <= dt <= 3.0, f"failsafe {dt} s after the stream stopped"
        assert any("offboard" in t.lower() for t in l.texts), l.texts
        assert armed(l)

    def holding(l):
        p = lpos(l)
        return math.sqrt(p.vx ** 2 + p.vy ** 2 + p.vz ** 2) < 0.05
    wait_all(links, holding, 10, "holding position")
    for l in links:
        assert abs(lpos(l).z - target[2]) < 1.0

    # Ground truth: fleet ENU, every vehicle climbed, never below ground.
    assert s.stop() == 0
    with open(truth) as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", "id", "x", "y", "z", "vx", "vy", "vz"]
    zmax = {}
    for r in rows[1:]:
        z = float(r[4])
        assert z >= 0.0
        zmax[int(r[1])] = max(zmax.get(int(r[1]), 0.0), z)
    assert sorted(zmax) == [1, 2, 3] and all(z > 3.5 for z in zmax.values()), zmax


def test_ardupilot_guided_takeoff_and_guid_timeout_three_vehicles(sitl):
    n = 3
    s = sitl(n, "ardupilot", "--time-scale", str(SCALE), "--position-hz", "20")
    links = [Link(s.port(i), i) for i in range(1, n + 1)]
    for l in links:
        l.hello()
    wait_all(links, lambda l: heartbeat(l) is not None, 10, "heartbeats")
    for l in links:
        assert heartbeat(l).autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert mavutil.mode_string_v10(heartbeat(l)) == "STABILIZE"
    # pymavlink's own mode switching, as for a real ArduCopter.
    for l in links:
        l.m.target_system = l.sysid
        assert l.m.mode_mapping()["GUIDED"] == 4
        l.m.set_mode("GUIDED")
    wait_all(links, lambda l: heartbeat(l).custom_mode == 4, 10, "GUIDED")
    assert command(links, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0)) == \
        [mavutil.mavlink.MAV_RESULT_ACCEPTED] * n
    wait_all(links, armed, 10, "armed")
    assert command(links, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, 5)) == \
        [mavutil.mavlink.MAV_RESULT_ACCEPTED] * n
    wait_all(links, lambda l: lpos(l) and abs(lpos(l).z + 5) < 0.15 and abs(lpos(l).vz) < 0.1, 20, "5 m")

    for l in links:
        l.setpoint = (VELOCITY_ONLY, (0, 0, 0), (1.5, 0, 0), (0, 0, 0))
    wait_all(links, lambda l: abs(lpos(l).vx - 1.5) < 0.05, 10, "1.5 m/s north")
    for l in links:
        l.setpoint = None
    t_last = {l.sysid: lpos(l).time_boot_ms for l in links}
    stopped = {}

    def stops(l):
        p = lpos(l)
        since = (p.time_boot_ms - t_last[l.sysid]) / 1000.0
        if since < 2.7:
            assert p.vx > 1.3, f"slowed {since} s after the last setpoint"
        if math.sqrt(p.vx ** 2 + p.vy ** 2 + p.vz ** 2) < 0.1:
            stopped.setdefault(l.sysid, since)
            return True
        return False
    wait_all(links, stops, 20, "stop after GUID_TIMEOUT")
    for sysid, since in stopped.items():
        assert 3.0 <= since <= 6.0, (sysid, since)
    assert all(heartbeat(l).custom_mode == 4 for l in links)


def test_signed_link_with_pymavlink(sitl):
    key = bytes(range(32))
    s = sitl(1, "px4", "--time-scale", str(SCALE), "--signing-key", key.hex())
    unsigned = Link(s.port(1), 1)
    unsigned.m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    signed = Link(s.port(1), 1, key=key)
    assert command([signed], mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0)) == \
        [mavutil.mavlink.MAV_RESULT_ACCEPTED]
    wait_all([signed], armed, 10, "armed over the signed link")
    # The unsigned client got nothing at all: it never became a peer.
    end = deadline(0.5)
    while time.monotonic() < end:
        unsigned.poll()
        time.sleep(0.01)
    assert "COMMAND_ACK" not in unsigned.last


def test_unknown_command_and_parameters(sitl):
    s = sitl(1, "px4", "--time-scale", str(SCALE))
    l = Link(s.port(1), 1)
    l.hello()
    wait_all([l], lambda l: heartbeat(l) is not None, 10, "heartbeat")
    # An id the dialect does not define.
    assert command([l], 31_337, (0,) * 7) == [mavutil.mavlink.MAV_RESULT_UNSUPPORTED]
    l.m.target_system, l.m.target_component = 1, 1
    l.m.param_set_send("COM_OF_LOSS_T", 2.0)
    wait_all([l], lambda l: "PARAM_VALUE" in l.last and l.last["PARAM_VALUE"].param_id == "COM_OF_LOSS_T", 10, "param")
    assert l.last["PARAM_VALUE"].param_value == pytest.approx(2.0)
