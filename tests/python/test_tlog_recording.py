"""A recording of case 2 through `aviary sitl`, read back by pymavlink: every UAV's acceleration
setpoints at the control rate, and heartbeats from every system.

Needs the built workspace: $AVIARY_BIN (default target/debug/aviary) and sitl_mock beside it.
"""
import json
import os
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

import pytest

from conftest import aviary_bin

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[2]
TIME_SCALE = 2.5
ACCEL_ONLY = 0x0C3F
COMP_ONBOARD = 191


@pytest.fixture(scope="module")
def case2_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("case2")
    proc = subprocess.run(
        [str(aviary_bin()), "sitl", "config/case2.toml", "--out", str(out),
         "--time-scale", str(TIME_SCALE), "--no-plots"],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def read(path: Path):
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    while True:
        m = log.recv_match(blocking=False)
        if m is None:
            return
        if m.get_type() != "BAD_DATA":
            yield m


def test_every_uav_streams_acceleration_setpoints_at_the_control_rate(case2_run):
    summary = json.loads((case2_run / "summary.json").read_text())
    assert summary["passed"], summary["failures"]
    fleet_n = summary["n_uavs"]
    for uid in range(1, fleet_n + 1):
        times = []
        for m in read(case2_run / "tlogs" / f"uav-{uid}.tlog"):
            if (m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and m.get_srcSystem() == uid
                    and m.get_srcComponent() == COMP_ONBOARD and m.type_mask == ACCEL_ONLY):
                assert m.coordinate_frame == mavutil.mavlink.MAV_FRAME_LOCAL_NED
                for a in (m.afx, m.afy, m.afz):
                    assert a == a and abs(a) <= 5.0 + 1e-3, f"uav {uid}: setpoint {a} out of limits"
                times.append(m._timestamp)
        assert len(times) > 1000, f"uav {uid}: only {len(times)} acceleration setpoints"
        # tlog times are wall-clock; the stack ran TIME_SCALE times faster than real time.
        span_sim_s = (times[-1] - times[0]) * TIME_SCALE
        rate_hz = (len(times) - 1) / span_sim_s
        assert 40.0 <= rate_hz <= 55.0, f"uav {uid}: {rate_hz:.1f} Hz of simulated time"


def test_heartbeats_from_every_system(case2_run):
    summary = json.loads((case2_run / "summary.json").read_text())
    n = summary["n_uavs"]
    seen = defaultdict(Counter)
    for uid in range(1, n + 1):
        for m in read(case2_run / "tlogs" / f"uav-{uid}.tlog"):
            if m.get_type() == "HEARTBEAT":
                seen[uid][(m.get_srcSystem(), m.get_srcComponent(), m.type)] += 1
    for uid in range(1, n + 1):
        # Its own autopilot (a quadrotor) and every other daemon (onboard controllers).
        assert seen[uid][(uid, 1, mavutil.mavlink.MAV_TYPE_QUADROTOR)] > 50, dict(seen[uid])
        for other in range(1, n + 1):
            if other != uid:
                assert seen[uid][(other, COMP_ONBOARD, mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER)] > 50, \
                    f"uav {uid} heard no heartbeats from daemon {other}"
    # The coordinator's log holds every daemon's heartbeat and its own (a GCS).
    coord = Counter()
    for m in read(case2_run / "tlogs" / "coordinator.tlog"):
        if m.get_type() == "HEARTBEAT":
            coord[(m.get_srcSystem(), m.type)] += 1
    assert coord[(250, mavutil.mavlink.MAV_TYPE_GCS)] > 50, dict(coord)
    for uid in range(1, n + 1):
        assert coord[(uid, mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER)] > 50, dict(coord)


def test_a_recording_converts_to_a_trajectory_that_passes_the_checks(case2_run):
    csv = case2_run / "recorded.csv"
    proc = subprocess.run(
        [sys.executable, str(REPO_ROOT / "tools" / "tlog2csv.py"), str(case2_run / "tlogs" / "coordinator.tlog"), str(csv),
         "--time-scale", str(TIME_SCALE)],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = csv.read_text().splitlines()
    assert lines[0] == "t,id,x,y,z,vx,vy,vz"
    rows = [l.split(",") for l in lines[1:]]
    n = json.loads((case2_run / "summary.json").read_text())["n_uavs"]
    assert {int(r[1]) for r in rows} == set(range(1, n + 1))
    by_t = defaultdict(dict)
    for r in rows:
        by_t[float(r[0])][int(r[1])] = tuple(map(float, r[2:5]))
    times = sorted(by_t)
    assert times[0] == 0.0 and times[-1] > 130.0, (times[0], times[-1])
    # The recorded flight keeps every pair beyond r_s, like the ground truth.
    worst = min(
        sum((a - b) ** 2 for a, b in zip(ps[i], ps[j])) ** 0.5
        for ps in by_t.values() for i in ps for j in ps if i < j
    )
    assert worst >= 1.0, worst
    # And it ends where the mock's ground truth ends (within the state rate's lag).
    truth = [l.split(",") for l in (case2_run / "trajectory.csv").read_text().splitlines()[1:]]
    t_end = max(float(r[0]) for r in truth)
    truth_end = {int(r[1]): tuple(map(float, r[2:5])) for r in truth if float(r[0]) == t_end}
    rec_end = by_t[times[-1]]
    for i in range(1, n + 1):
        # Lateral and vertical: the barrier moves along x, so compare y and z only.
        assert abs(rec_end[i][1] - truth_end[i][1]) < 0.5 and abs(rec_end[i][2] - truth_end[i][2]) < 0.5, \
            (i, rec_end[i], truth_end[i])
