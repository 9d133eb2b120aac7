"""A ground station flies the swarm through a gap, as an operator would: MAVProxy (the real
program) connects to the coordinator's GCS link of `aviary sitl --gcs`, loads a QGC WPL 110 plan
with `wp load`, starts it with `long MISSION_START` (repeated until the coordinator accepts: it
waits until every daemon holds the mission), and the formation flies the plan, not the fleet
file's barrier: 20 m east, a turn north, 40 m north through the 8 m gap between two buildings
(tests/python/scenarios/gap_mission.toml), holding at the last waypoint. The flight must pass
aviary's own checks (every pair >= r_s all flight, no contact, final RMS <= 0.25 m) and end at
the plan's last waypoint.
"""
import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from conftest import REPO_ROOT, aviary_bin, deadline, free_udp_base

SCENARIO = REPO_ROOT / "tests" / "python" / "scenarios" / "gap_mission.toml"
COORD = 250
# aviary sitl's fleet origin (its default home).
ORIGIN = (47.397742, 8.545594, 488.0)
SCALE = 4.0


def mavproxy_exe() -> str:
    here = Path(sys.executable).parent / "mavproxy.py"
    if not here.exists():
        pytest.fail("mavproxy.py not found: pip install -r tests/python/requirements.txt")
    return str(here)


def stop(sitl, console):
    """Stops `aviary sitl` if it still runs (SIGTERM: it stops its stack) and closes its log."""
    if sitl.poll() is None:
        sitl.send_signal(signal.SIGTERM)
        sitl.wait(timeout=30)
    console.close()


def passed_summary(tmp_path: Path, sitl, out: Path) -> dict:
    """summary.json of a flight that exited 0 and passed aviary's checks."""
    assert sitl.returncode == 0, (tmp_path / "sitl_console.txt").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["passed"], summary["failures"]
    return summary


def final_centre(out: Path) -> tuple[float, float]:
    """The formation's centre (x, y) at the end of the flight, from trajectory.csv."""
    last = {}
    with open(out / "trajectory.csv") as f:
        for row in csv.DictReader(f):
            last[row["id"]] = (float(row["x"]), float(row["y"]))
    return (sum(p[0] for p in last.values()) / len(last), sum(p[1] for p in last.values()) / len(last))


def plan_file(path: Path, legs_m, land: bool = False):
    """Home, then waypoints `legs_m` ((east, north) m from home, at 5 m), then NAV_LAND at the last
    if `land` (QGC WPL 110, as `wp save` writes)."""
    lat, lon, alt = ORIGIN
    m_per_deg_lat = 111_195.0
    m_per_deg_lon = 111_195.0 * 0.677_26  # cos(47.4 deg)
    rows = [(0, 1, 0, 16, lat, lon, alt)] + [
        (k + 1, 0, 3, 16, lat + n / m_per_deg_lat, lon + e / m_per_deg_lon, 5.0) for k, (e, n) in enumerate(legs_m)]
    if land:
        e, n = legs_m[-1]
        rows.append((len(rows), 0, 3, 21, lat + n / m_per_deg_lat, lon + e / m_per_deg_lon, 0.0))
    text = "QGC WPL 110\n" + "".join(
        f"{seq}\t{cur}\t{frame}\t{cmd}\t0\t0\t0\t0\t{la:.8f}\t{lo:.8f}\t{al:.6f}\t1\n"
        for seq, cur, frame, cmd, la, lo, al in rows)
    path.write_text(text)
    return len(rows)


def fly_with_mavproxy(tmp_path: Path, scenario: Path, legs_m, scale: float, land: bool = False,
                      wait_s: float = 0.0):
    """`aviary sitl SCENARIO --gcs`, with MAVProxy (the real program) as its ground station: `wp
    load` of a plan flying `legs_m`, then, `wait_s` wall seconds later, `long MISSION_START`
    repeated until the coordinator accepts it (it waits until every daemon holds the mission).
    Returns the finished `aviary sitl` process and its output folder."""
    out = tmp_path / "flight"
    port = free_udp_base(1)
    plan = tmp_path / "plan.waypoints"
    n_items = plan_file(plan, legs_m, land)
    console = open(tmp_path / "sitl_console.txt", "w")
    sitl = subprocess.Popen(
        [str(aviary_bin()), "sitl", str(scenario), "--out", str(out), "--time-scale", str(scale),
         "--gcs", f"udpin:127.0.0.1:{port}", "--gcs-wait-s", "240", "--no-plots"],
        stdout=console, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    mp = subprocess.Popen(
        [sys.executable, mavproxy_exe(), f"--master=udpout:127.0.0.1:{port}", "--source-system=255",
         f"--target-system={COORD}", "--nowait", "--default-modules=link,wp,cmdlong"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    threading.Thread(target=lambda: [lines.append(l) for l in mp.stdout], daemon=True).start()

    def say(cmd):
        mp.stdin.write(cmd + "\n")
        mp.stdin.flush()

    def wait_output(text, timeout_s):
        end = deadline(timeout_s)
        while time.monotonic() < end:
            if any(text in l for l in lines):
                return
            assert sitl.poll() is None, "aviary sitl exited early:\n" + (tmp_path / "sitl_console.txt").read_text()
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy never printed {text!r}:\n{''.join(lines)}")

    try:
        wait_output(f"Detected vehicle {COORD}:1", 60)
        say(f"wp load {plan}")
        wait_output(f"Sent all {n_items} waypoints", 30)
        time.sleep(wait_s)
        # The coordinator hands the plan on to every daemon first; until then it answers DENIED.
        end = deadline(60)
        while not any("Got COMMAND_ACK: MISSION_START: ACCEPTED" in l for l in lines):
            assert time.monotonic() < end, "MISSION_START never accepted:\n" + "".join(lines)
            say("long MISSION_START")
            time.sleep(1.0)
        sitl.wait(timeout=240)
    finally:
        if mp.poll() is None:
            mp.kill()
            mp.wait(timeout=10)
        stop(sitl, console)
    return sitl, out


def test_mavproxy_loads_a_plan_starts_it_and_the_swarm_flies_it_through_a_gap(tmp_path):
    sitl, out = fly_with_mavproxy(tmp_path, SCENARIO, [(20, 0), (20, 40)], SCALE)
    summary = passed_summary(tmp_path, sitl, out)
    assert summary["min_pair_distance_m"] >= summary["safety_range_m"]
    assert summary["min_building_clearance_m"] > 0.0
    assert summary["final_formation_rms_m"] <= 0.25
    # The mission's route, not the fleet file's eastbound barrier: the formation ends around its
    # last waypoint (20 m east, 40 m north), north of the buildings' gap.
    cx, cy = final_centre(out)
    assert abs(cx - 20.0) < 2.0 and abs(cy - 40.0) < 2.0, (cx, cy)
    coord_log = (out / "logs" / "coordinator.log").read_text()
    assert "mission accepted and saved" in coord_log
    assert "mission item reached" in coord_log
    assert (out / "mission.waypoints").read_text().startswith("QGC WPL 110\n")


def test_pymavlink_pauses_and_continues_a_flying_mission_and_a_restarted_coordinator_resumes_it(tmp_path):
    """A pymavlink script as the ground station of `aviary sitl --gcs` (the same gap scenario):
    a bad mission is refused and the good one downloads as uploaded; MISSION_START (retried
    until every daemon holds the mission); DO_PAUSE_CONTINUE 0 while the formation flies east,
    and no UAV moves more than 0.5 m while paused (the coordinator's relayed GLOBAL_POSITION_INT
    of every UAV); continue; then aviary sitl SIGKILLs the coordinator at mission time 45 s and
    starts it again 4 s later: it loads the mission file and the formation flies the route to its
    end through the gap, the flight passing aviary's checks."""
    from pymavlink import mavutil
    from test_coordinator_missions import command, download, item, upload

    mav = mavutil.mavlink
    out = tmp_path / "flight"
    port = free_udp_base(1)
    console = open(tmp_path / "sitl_console.txt", "w")
    sitl = subprocess.Popen(
        [str(aviary_bin()), "sitl", str(SCENARIO), "--out", str(out), "--time-scale", str(SCALE),
         "--gcs", f"udpin:127.0.0.1:{port}", "--gcs-wait-s", "240", "--no-plots",
         "--kill-coordinator-at", "45", "--restart-coordinator-after", "4"],
        stdout=console, stderr=subprocess.STDOUT, text=True)

    def sim_sleep(s):
        time.sleep(s / SCALE)

    try:
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        end = deadline(60)
        while True:
            assert time.monotonic() < end, "no heartbeat from the coordinator"
            assert sitl.poll() is None, (tmp_path / "sitl_console.txt").read_text()
            m.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if hb is not None and hb.get_srcSystem() == COORD:
                break
        good = [item(0, 0, 0, 0), item(1, 0, 20, 5), item(2, 40, 20, 5)]
        bad = [dict(it) for it in good]
        bad[2]["command"] = mav.MAV_CMD_NAV_LOITER_TIME
        assert upload(m, bad) == mav.MAV_MISSION_UNSUPPORTED
        assert upload(m, good) == mav.MAV_MISSION_ACCEPTED
        assert upload(m, bad) == mav.MAV_MISSION_UNSUPPORTED
        assert download(m) == good, "the refused upload left the mission as it was"
        end = deadline(60)
        while command(m, mav.MAV_CMD_MISSION_START) != mav.MAV_RESULT_ACCEPTED:
            assert time.monotonic() < end, "MISSION_START never accepted"
            time.sleep(0.5)
        # Let the formation fly east (its turn begins some 14 m east), then pause it.
        sim_sleep(11)
        assert command(m, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0) == mav.MAV_RESULT_ACCEPTED
        sim_sleep(5)  # settle on the frozen goals
        first: dict[int, tuple[float, float, float]] = {}
        worst = 0.0
        end = time.monotonic() + 10 / SCALE
        while time.monotonic() < end:
            p = m.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.5)
            if p is None or p.get_srcSystem() not in (1, 2, 3, 4):
                continue
            xyz = (p.lat * 1e-7 * 111_195.0, p.lon * 1e-7 * 111_195.0 * 0.677_26, p.relative_alt * 1e-3)
            ref = first.setdefault(p.get_srcSystem(), xyz)
            worst = max(worst, sum((a - b) ** 2 for a, b in zip(xyz, ref)) ** 0.5)
        assert sorted(first) == [1, 2, 3, 4], f"positions relayed for {sorted(first)}"
        print(f"paused 10 s: largest UAV displacement {worst:.3f} m")
        assert worst <= 0.5, f"a UAV moved {worst:.3f} m while paused"
        assert command(m, mav.MAV_CMD_DO_PAUSE_CONTINUE, 1) == mav.MAV_RESULT_ACCEPTED
        sitl.wait(timeout=240)
    finally:
        stop(sitl, console)
    summary = passed_summary(tmp_path, sitl, out)
    assert summary["coordinator"]["killed_at_mission_s"] >= 45.0
    assert summary["coordinator"]["restarted_after_s"] == 4.0
    restarted = (out / "logs" / "coordinator-2.log").read_text()
    assert "saved mission loaded" in restarted
    assert "mission under way" in restarted or "taking over" in restarted, restarted[-2000:]
    cx, cy = final_centre(out)
    assert abs(cx - 20.0) < 2.0 and abs(cy - 40.0) < 2.0, (cx, cy)


CROSSING = REPO_ROOT / "tests" / "python" / "scenarios" / "gcs_crossing.toml"


def rows_by_uav(path: Path) -> dict[int, list[tuple[float, float, float, float]]]:
    """(t, x, y, z) rows of a `t,id,x,y,z,...` CSV, by UAV id."""
    by: dict[int, list] = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            by.setdefault(int(r["id"]), []).append((float(r["t"]), float(r["x"]), float(r["y"]), float(r["z"])))
    return by


def mission_start_from_tracks(out: Path) -> float:
    """Outside the stack's own records: the mock time at which the coordinator's mission clock read
    0, as the shift of its goals (goals.csv, mission time) that best matches the vehicles'
    ground truth (trajectory.csv, mock time) over the mission's flying part (0.1 s grid)."""
    truth, goals = rows_by_uav(out / "trajectory.csv"), rows_by_uav(out / "goals.csv")

    def err(shift):
        s, n = 0.0, 0
        for uav, g in goals.items():
            tr = truth[uav]
            for t, x, y, _ in g[::10]:
                k = round((t + shift - tr[0][0]) / 0.1)
                if 5.0 <= t <= 45.0 and 0 <= k < len(tr):
                    s += (tr[k][1] - x) ** 2 + (tr[k][2] - y) ** 2
                    n += 1
        return s / n if n else float("inf")

    return min((err(k * 0.1), k * 0.1) for k in range(0, 1500))[1]


def clearance_and_pairs(out: Path, scenario: dict, mission_start_s: float) -> tuple[float, float]:
    """The smallest obstacle clearance and pair distance of the ground truth, the scripted
    obstacles moved on the mission clock started at mock time `mission_start_s`."""
    per_t: dict[float, list] = {}
    with open(out / "trajectory.csv") as f:
        for r in csv.DictReader(f):
            per_t.setdefault(float(r["t"]), []).append((float(r["x"]), float(r["y"]), float(r["z"])))
    clearance, pair = float("inf"), float("inf")
    for t, ps in per_t.items():
        tm = t - mission_start_s
        for o in scenario["obstacles"]:
            dt = max(0.0, tm - o.get("start_s", 0.0))
            v = o.get("velocity", [0.0, 0.0, 0.0])
            c = [o["center"][k] + v[k] * dt for k in range(3)]
            for p in ps:
                if o["shape"] == "sphere":
                    d = sum((p[k] - c[k]) ** 2 for k in range(3)) ** 0.5 - o["radius"]
                else:
                    d = ((p[0] - c[0]) ** 2 + (p[1] - c[1]) ** 2) ** 0.5 - o["radius"]
                clearance = min(clearance, d)
        for a in range(len(ps)):
            for b in range(a + 1, len(ps)):
                pair = min(pair, sum((ps[a][k] - ps[b][k]) ** 2 for k in range(3)) ** 0.5)
    return clearance, pair


def test_a_mission_started_after_a_wait_keeps_clear_of_a_moving_obstacle_as_the_scenario_route_does(tmp_path):
    """MAVProxy uploads the scenario's own route as a plan ending in NAV_LAND and starts it 6 s
    after the upload; a ball crosses the first leg on the mission clock. The flight must pass
    aviary's checks with the obstacles placed where the daemons saw them (each daemon's recorded
    mission clock), and an outside check of the ground truth agrees: the mission started where the
    vehicles' tracks say it did, every clearance positive and every pair at r_s or more on that
    clock, as `aviary sim` flies the same route from the scenario file. The landing at the end is
    not taken for the final formation."""
    import tomllib
    scenario = tomllib.loads(CROSSING.read_text())
    sim_out = tmp_path / "sim"
    subprocess.run([str(aviary_bin()), "sim", str(CROSSING), "--out", str(sim_out), "--no-plots"],
                   check=True, capture_output=True, timeout=120)
    sim = json.loads((sim_out / "summary.json").read_text())
    assert sim["passed"], sim["failures"]

    sitl, out = fly_with_mavproxy(tmp_path, CROSSING, [(30, 0), (30, 20)], 2.0, land=True, wait_s=6.0)
    summary = passed_summary(tmp_path, sitl, out)
    start_s = mission_start_from_tracks(out)
    clearance, pair = clearance_and_pairs(out, scenario, summary["mission_start_s"])
    print(f"mission start (mock s): recorded {summary['mission_start_s']:.2f}, from the tracks {start_s:.2f}; "
          f"obstacle clearance: sitl --gcs {summary['min_obstacle_clearance_m']:.3f} m (outside {clearance:.3f} m), "
          f"sim from the scenario file {sim['min_obstacle_clearance_m']:.3f} m; min pair {pair:.3f} m; "
          f"mission clocks apart at most {summary['mission_clock_spread_s']:.3f} s")
    # The goals lead the vehicles by the stack's delay: the tracks put the start a little later.
    assert -0.5 <= start_s - summary["mission_start_s"] <= 1.5, (start_s, summary["mission_start_s"])
    assert summary["mission_clock_spread_s"] <= 0.2
    assert summary["min_obstacle_clearance_m"] > 0.0 and clearance > 0.0
    assert summary["min_pair_distance_m"] >= summary["safety_range_m"] and pair >= summary["safety_range_m"]
    # The ball came within a few metres of the formation: the check had something to check.
    assert summary["min_obstacle_clearance_m"] < 3.0
