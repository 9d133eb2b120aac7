"""Attacks on a formation flying through `aviary sitl` (unsigned fleet: the defences are the
kernel's connected autopilot sockets, the senders' address allowlist and the daemons' plausibility
checks), played by one attacker process (tests/python/attacker.py) at different times of one
flight, then checked on the mock's ground truth (trajectory.csv), the stack's logs and tlogs. The last
attack, a forged DO_SET_MODE at one autopilot, takes that UAV out of the formation for the rest of
the flight: the others must keep r_s from it and finish in formation without it.
A small signed coordinator of our own checks the signed decoder (unsigned, forged, replayed and
far-future frames) and its signing window: frames captured before a restart replayed after it,
a frame replayed to a receiver that never heard its sender, and frames stamped ahead.

Needs the built workspace: $SITL_MOCK_BIN and $AVIARY_BIN (default target/debug/...).
"""
import json
import math
import os
import re
import signal
import socket
import subprocess
import time
from collections import defaultdict
from pathlib import Path

import pytest

from conftest import aviary_bin, deadline, free_udp_base
import attacker as atk

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIO = Path(__file__).resolve().parent / "scenarios" / "attack_row4.toml"
SCALE = 1.0  # x1: at x2 a one-second stall of a loaded machine trips the offboard-loss failsafe at take-off
N = 4
ROW_Y = (-4.5, -1.5, 1.5, 4.5)
ALT_M = 5.0
R_S = 1.0
BARRIER_START_S = 5.0  # mission time the barrier starts moving (+x, 1 m/s)
OUTSIDERS = (0, 42, 250, 255)  # not UAVs of the fleet (250 coordinator, 255 operator)


def wall_phase(w, name, seconds):
    """An attack phase: wall start/end and the sim times (from the vehicles' telemetry)."""
    t0, s0 = time.time(), w.sim_now()
    return {"name": name, "wall0": t0, "sim0": s0, "seconds": seconds}


def end_phase(w, ph):
    ph["wall1"], ph["sim1"] = time.time(), w.sim_now()
    return ph


def run_for(w, seconds, period_s, step):
    """step(k) every period_s for `seconds` (bounded count), polling the watcher between."""
    end = time.monotonic() + seconds
    nxt = time.monotonic()
    k = 0
    while time.monotonic() < end and k < int(seconds / period_s) + 2:
        now = time.monotonic()
        if now >= nxt:
            step(k)
            k += 1
            nxt += period_s
        w.poll()
        time.sleep(min(0.002, max(0.0, nxt - time.monotonic())))
    return k


def play_attacks(out, fleet):
    """The whole attack script, against the running stack. Returns what was played."""
    w = atk.Watcher(fleet)
    w.scale = SCALE
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((atk.LOCALHOST, 0))
    s.setblocking(False)

    def send(buf, addr):
        try:
            s.sendto(buf, addr)
        except (BlockingIOError, ConnectionRefusedError):
            pass

    rec = {"phases": {}}
    try:
        w.wait(lambda: len(w.pos) == N and w.sim_now() is not None, 60, "telemetry of every vehicle")
        # Attack once every UAV is at formation height and the row flies (barrier moving).
        w.wait(lambda: all(p[1][2] > ALT_M - 0.5 for p in w.pos.values()), 60, "every UAV at 4.5 m")
        t_air = w.sim_now()
        rec["airborne_sim"] = t_air
        w.wait(lambda: w.sim_now() >= t_air + 3.0, 10, "baseline")
        ms = lambda: int(w.sim_now() * 1000)  # noqa: E731

        # 1. Forged telemetry and heartbeats on every daemon's autopilot link.
        links = {}
        for uid, u in fleet.uavs.items():
            found = atk.connected_to(u["link"][1])
            assert len(found) == 1, (uid, found)
            links[uid] = found[0]
        rec["links"] = links
        # Sending from the autopilot's own address is not possible: its port is taken.
        spoof = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        spoof.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            spoof.bind(fleet.uavs[1]["link"])
            rec["bind_autopilot_port"] = "bound"
        except OSError as e:
            rec["bind_autopilot_port"] = f"refused: {e.strerror}"
        finally:
            spoof.close()
        mavs = {uid: atk.encoder(uid, atk.COMP_AUTOPILOT) for uid in fleet.uavs}
        ph = wall_phase(w, "autopilot", 3.0)
        sent = defaultdict(int)

        def forge(k):
            for uid, addr in links.items():
                send(atk.forged_fix(mavs[uid], fleet, ms()), addr)
                sent["fix"] += 1
                if k % 20 == 0:
                    send(atk.forged_heartbeat(mavs[uid]), addr)
                    sent["heartbeat"] += 1
        run_for(w, 3.0, 1 / 200, forge)
        rec["phases"]["autopilot"] = {**end_phase(w, ph), "sent": dict(sent)}

        w.wait(lambda: w.sim_now() >= ph["sim1"] + 1.0, 5, "a pause")
        # 2. Phantom neighbours: outsiders, and members' ids from the attacker's address, next to
        # every UAV (1.2 m across the row) and at 1000 m/s, to every daemon and the coordinator.
        ph = wall_phase(w, "phantoms", 1.5)
        sent = defaultdict(int)
        swarm = [u["swarm"] for u in fleet.uavs.values()] + [fleet.coordinator_addr]

        def phantoms(k):
            for uid, (_, p) in list(w.pos.items()):
                near = (p[0], p[1] + 1.2, p[2])
                for sid in OUTSIDERS + tuple(fleet.uavs):
                    v = (1000.0, 0.0, 0.0) if k % 2 else (1.0, 0.0, 0.0)
                    buf = atk.state_frame(sid, near, v, ms())
                    for a in swarm:
                        send(buf, a)
                        sent["state_from_outsider" if sid in OUTSIDERS else "state_from_member_id"] += 1
        steps = run_for(w, 1.5, 1 / 20, phantoms)
        rec["phases"]["phantoms"] = {**end_phase(w, ph), "sent": dict(sent), "steps": steps}

        # 3. Absurd obstacles and goals.
        ph = wall_phase(w, "obstacles_goals", 1.5)
        sent = defaultdict(int)

        def absurd(k):
            for uid, (_, p) in list(w.pos.items()):
                d = fleet.uavs[uid]["swarm"]
                for sid in (255, 250, 42):
                    send(atk.obstacle_frame(sid, 90, p, 1e30, ms()), d)
                    send(atk.obstacle_frame(sid, 91, p, 50.0, ms()), d)
                    # Within the radius limit, but around this UAV (sent to it alone).
                    send(atk.obstacle_frame(sid, 92 + uid, p, 2.0, ms()), d)
                    sent["obstacle"] += 3
                for sid in (250, 255):
                    send(atk.goal_frame(sid, uid, (1e30, 1e30, -1e30), ms()), d)
                    send(atk.goal_frame(sid, uid, (p[0] + 150.0, p[1], p[2]), ms()), d)
                    sent["goal"] += 2
        steps = run_for(w, 1.5, 1 / 20, absurd)
        rec["phases"]["obstacles_goals"] = {**end_phase(w, ph), "sent": dict(sent), "steps": steps}

        # 4. Floods at every port, after a quiet window of the same length to compare with.
        quiet = wall_phase(w, "quiet", 2.0)
        run_for(w, 2.0, 0.05, lambda k: None)
        rec["phases"]["quiet"] = end_phase(w, quiet)
        ph = wall_phase(w, "flood", 2.0)
        fl = atk.flood(swarm, 2.0, 400_000)
        rec["phases"]["flood"] = {**end_phase(w, ph), "sent": {f"{h}:{p}": n for (h, p), n in fl.items()}}
        w.poll()
        after = wall_phase(w, "after", 2.0)
        run_for(w, 2.0, 0.05, lambda k: None)
        rec["phases"]["after"] = end_phase(w, after)

        # 5. A forged command at an autopilot (an unsigned link takes commands from anyone):
        # DO_SET_MODE POSCTL to the UAV at the +y edge, as a ground station would send it. It
        # leaves OFFBOARD and holds where it is; the row flies on without it.
        edge = max(w.pos, key=lambda i: w.pos[i][1][1])
        ph = wall_phase(w, "command", 0.0)
        gcs = atk.encoder(255, atk.COMP_GCS)
        send(atk.forged_set_mode(gcs, edge, 3), fleet.uavs[edge]["link"])
        w.wait(lambda: w.mode.get(edge) == atk.PX4_POSCTL, 5, f"UAV {edge} out of OFFBOARD")
        rec["phases"]["command"] = {**end_phase(w, ph), "uav": edge}
    finally:
        s.close()
        w.close()
    (out / "attacks.json").write_text(json.dumps(rec, indent=1, default=str))
    return rec


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("attacks")
    rec, rc, fleet = atk.attacked_flight(aviary_bin(), SCENARIO, out, SCALE, N,
                                         lambda fleet: play_attacks(out, fleet), REPO_ROOT)
    return out, rec, rc, fleet


# ---------------------------------------------------------------------------------------------
# Reading the outputs

def trajectory(path):
    """{t: {id: (x, y, z)}} of trajectory.csv."""
    traj = defaultdict(dict)
    import csv
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            traj[round(float(r["t"]), 3)][int(r["id"])] = (float(r["x"]), float(r["y"]), float(r["z"]))
    return dict(sorted(traj.items()))


def log_text(out, name):
    return (out / "logs" / f"{name}.log").read_text(errors="replace")


def last_counters(text):
    """The last 'swarm counters' line's fields: received, dropped and by_reason as a dict."""
    lines = [ln for ln in text.splitlines() if "swarm counters" in ln]
    assert lines, "no swarm counters line"
    ln = re.sub(r"\x1b\[[0-9;]*m", "", lines[-1])
    f = {"received": int(re.search(r"received=(\d+)", ln).group(1)),
         "dropped": int(re.search(r"dropped=(\d+)", ln).group(1))}
    by = re.search(r'by_reason=("?)([a-z_=0-9 ]+)\1', ln).group(2)
    f["by_reason"] = {} if by.strip() == "none" else {k: int(v) for k, v in (p.split("=") for p in by.split())}
    return f


def refused_reasons(text):
    """The reasons of the daemon core's 'swarm message refused' lines."""
    clean = re.sub(r"\x1b\[[0-9;]*m", "", text)
    return {m.group(1) for ln in clean.splitlines() if "swarm message refused" in ln
            for m in [re.search(r'reason="?([a-z_]+)', ln)] if m}


def tlog_times(path, keep):
    """Wall times (s) of the tlog's frames for which keep(msg) holds."""
    m = mavutil.mavlink_connection(str(path), robust_parsing=True)
    out = []
    for _ in range(2_000_000):
        msg = m.recv_match()
        if msg is None:
            break
        if msg.get_type() != "BAD_DATA" and keep(msg):
            out.append(msg._timestamp)
    return out


def expected(t, mission_start_s, uid_y):
    """Where the row's UAV at uid_y should be at mock time t: the barrier's centre in x."""
    return (max(0.0, t - mission_start_s - BARRIER_START_S) * 1.0, uid_y, ALT_M)


@pytest.fixture(scope="module")
def truth(flight):
    out = flight[0]
    return trajectory(out / "trajectory.csv"), json.loads((out / "summary.json").read_text())


# ---------------------------------------------------------------------------------------------
# The flight

def test_the_attacked_flight_passed(flight, truth):
    """Passed: every pair >= r_s, no contact, the final formation of the UAVs still in it
    (all but the one the forged command took away) within its RMS bound."""
    out, rec, rc, _ = flight
    _, summary = truth
    assert rc == 0, (out / "sitl_console.txt").read_text()
    assert summary["passed"], summary["failures"]
    assert summary["min_pair_distance_m"] >= R_S


def test_every_pair_kept_r_s_and_nobody_climbed(truth):
    traj, _ = truth
    worst, top = math.inf, -math.inf
    for t, ps in traj.items():
        for i in ps:
            top = max(top, ps[i][2])
            for j in ps:
                if i < j:
                    worst = min(worst, math.dist(ps[i], ps[j]))
    assert worst >= R_S, worst
    assert top <= ALT_M + 1.0, top


def deviations(traj, summary, t0, t1):
    """Per UAV, the largest distance from its place in the row over [t0, t1] (mock time), and
    the mean of that distance, with the row's order by y taken from the first sample."""
    first = traj[min(t for t in traj if t >= t0)]
    order = sorted(first, key=lambda i: first[i][1])
    ys = dict(zip(order, ROW_Y))
    worst, mean = {}, {}
    for i in order:
        d = [math.dist(ps[i], expected(t, summary["mission_start_s"], ys[i])) for t, ps in traj.items()
             if t0 <= t <= t1 and i in ps]
        worst[i], mean[i] = max(d), sum(d) / len(d)
    return worst, mean


def test_no_uav_moved_during_or_after_any_attack(flight, truth):
    """Each UAV stays in its place in the row (the barrier's centre in x, its y, 5 m) while the
    attacks play and 2 s after, as close as before them."""
    _, rec, _, _ = flight
    traj, summary = truth
    ph = rec["phases"]
    base_w, base_m = deviations(traj, summary, rec["airborne_sim"] + 1.0, ph["autopilot"]["sim0"])
    att_w, att_m = deviations(traj, summary, ph["autopilot"]["sim0"], ph["after"]["sim1"])
    print(f"row deviation before: worst {max(base_w.values()):.3f} m; during/after attacks: "
          f"worst {max(att_w.values()):.3f} m, means {[round(v, 3) for v in att_m.values()]}")
    for i in att_w:
        assert att_w[i] <= max(0.5, base_w[i] + 0.3), (i, att_w[i], base_w[i])


# ---------------------------------------------------------------------------------------------
# 1. Forged autopilot telemetry

def log_lines(text, wall0, wall1):
    """The log's lines stamped within [wall0, wall1] (epoch seconds), ANSI colours removed."""
    from datetime import datetime
    out = []
    for ln in re.sub(r"\x1b\[[0-9;]*m", "", text).splitlines():
        m = re.match(r"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d+)Z", ln)
        if m and wall0 <= datetime.fromisoformat(m.group(1)[:26] + "+00:00").timestamp() <= wall1:
            out.append(ln)
    return out


def test_forged_telemetry_on_the_autopilot_link_is_dropped_by_the_kernel(flight):
    """The daemons' autopilot sockets are connect()ed to the mock: the forged frames, sent from
    another port, never reach them (not even as counted drops), and the autopilot's own port
    cannot be taken."""
    out, rec, _, fleet = flight
    a = rec["phases"]["autopilot"]
    assert a["sent"]["fix"] >= 4 * 200 * 2.5, a["sent"]
    assert sorted(rec["links"]) == sorted(fleet.uavs) and all(a[0] == "127.0.0.1" for a in rec["links"].values())
    assert rec["bind_autopilot_port"].startswith("refused"), rec["bind_autopilot_port"]
    for uid in fleet.uavs:
        lines = log_lines(log_text(out, f"uav-{uid}"), a["wall0"], rec["phases"]["command"]["wall0"])
        for bad in ("autopilot-link frame dropped", "own telemetry jumped", "failsafe", "holding position",
                    "vehicle left our control", "autopilot state", "extrapolating"):
            assert not [ln for ln in lines if bad in ln], (uid, bad, lines)


# ---------------------------------------------------------------------------------------------
# 2-4. Swarm input: counted drops

def last_core_refusals(text):
    lines = [ln for ln in re.sub(r"\x1b\[[0-9;]*m", "", text).splitlines()
             if "swarm messages refused by the core" in ln]
    assert lines, "no core refusal summary"
    by = re.search(r"refused=([a-z_=0-9 ]+)", lines[-1]).group(1)
    return {k: int(v) for k, v in (p.split("=") for p in by.split())}


def test_phantoms_obstacles_and_goals_were_dropped_and_counted(flight):
    """Per daemon, each attack frame is one drop under the reason expected: senders not at their
    configured address (0, 42, 250, the members' ids) at the transport, the operator's id (255,
    accepted from anywhere) by the core's role and plausibility checks. The coordinator counts
    the phantom states by address too."""
    out, rec, _, fleet = flight
    ph = rec["phases"]
    k_ph, k_og = ph["phantoms"]["steps"], ph["obstacles_goals"]["steps"]
    ids = len(OUTSIDERS) + N
    # Per daemon: the states of every id but 255 (one per UAV position per step), and the
    # obstacles (3 each) and goals (2) of 250 and 42 (goals from 250 only).
    want_addr = k_ph * N * (ids - 1) + k_og * (3 * 2 + 2)
    want_core = {"wrong_role": k_ph * N, "obstacle_too_large": 2 * k_og, "obstacle_encloses_us": k_og,
                 "position_out_of_volume": k_og, "goal_outside_region": k_og}
    report = {}
    for uid in fleet.uavs:
        text = log_text(out, f"uav-{uid}")
        c = last_counters(text)
        core = last_core_refusals(text)
        report[uid] = (c["by_reason"], core)
        assert 0.95 * want_addr <= c["by_reason"].get("sender_address", 0) <= want_addr, (uid, c, want_addr)
        for r, n in want_core.items():
            assert 0.95 * n <= core.get(r, 0) <= n, (uid, r, core, want_core)
        assert set(core) == set(want_core), core
        assert set(c["by_reason"]) <= {"sender_address", "malformed"}, c
        assert "following the operator's goal" not in text
    c = last_counters(log_text(out, "coordinator"))
    report["coordinator"] = c["by_reason"]
    want = k_ph * N * (ids - 1)
    assert 0.95 * want <= c["by_reason"].get("sender_address", 0) <= want, (c, want)
    joined = re.findall(r"uav_id=(\d+).*joined the formation|joined the formation.*uav_id=(\d+)", log_text(out, "coordinator"))
    assert {int(a or b) for a, b in joined} == set(fleet.uavs), joined
    print("drops:", report, "expected sender_address per daemon", want_addr, "core", want_core)


def test_a_flood_is_counted_and_does_not_thin_the_goal_and_state_streams(flight):
    out, rec, _, fleet = flight
    ph = rec["phases"]
    quiet, fl = ph["quiet"], ph["flood"]
    sent = sum(fl["sent"].values())
    assert sent >= 10_000, fl["sent"]

    def rate(times, p):
        return sum(p["wall0"] <= t < p["wall1"] for t in times) / (p["wall1"] - p["wall0"])
    figures = {}
    for uid in fleet.uavs:
        goals = tlog_times(out / "tlogs" / f"uav-{uid}.tlog",
                           lambda m: m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and m.get_srcSystem() == 250)
        states = tlog_times(out / "tlogs" / f"uav-{uid}.tlog",
                            lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.get_srcComponent() == 191
                            and m.get_srcSystem() != uid)
        figures[f"uav-{uid} goals/s"] = (rate(goals, quiet), rate(goals, fl))
        figures[f"uav-{uid} states/s"] = (rate(states, quiet), rate(states, fl))
        c = last_counters(log_text(out, f"uav-{uid}"))
        figures[f"uav-{uid} malformed"] = c["by_reason"].get("malformed", 0)
        assert c["by_reason"].get("malformed", 0) > 0, c
    states = tlog_times(out / "tlogs" / "coordinator.tlog",
                        lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.get_srcComponent() == 191)
    figures["coordinator states/s"] = (rate(states, quiet), rate(states, fl))
    c = last_counters(log_text(out, "coordinator"))
    figures["coordinator malformed"] = c["by_reason"].get("malformed", 0)
    print("flood:", sent, "datagrams;", figures)
    for k, v in figures.items():
        if isinstance(v, tuple):
            assert v[0] > 0 and v[1] >= 0.9 * v[0], (k, v)


def test_every_uav_reports_its_counters_in_sys_status(flight):
    """The daemons' SYS_STATUS (with every heartbeat) reaches the coordinator: after the flood
    each UAV reports swarm drops (errors_comm) and a drop rate during it, and the coordinator
    logs the fleet's counters."""
    out, rec, _, fleet = flight
    fl = rec["phases"]["flood"]
    m = mavutil.mavlink_connection(str(out / "tlogs" / "coordinator.tlog"), robust_parsing=True)
    last, peak_rate = {}, defaultdict(int)
    for _ in range(2_000_000):
        msg = m.recv_match(type="SYS_STATUS")
        if msg is None:
            break
        if msg.get_srcComponent() == atk.COMP_ONBOARD:
            last[msg.get_srcSystem()] = msg.errors_comm
            if fl["wall0"] <= msg._timestamp <= fl["wall1"] + 1.5:
                peak_rate[msg.get_srcSystem()] = max(peak_rate[msg.get_srcSystem()], msg.drop_rate_comm)
    print("SYS_STATUS errors_comm:", last, "peak drop_rate_comm (c%) in the flood:", dict(peak_rate))
    assert set(last) == set(fleet.uavs), last
    for uid in fleet.uavs:
        assert last[uid] > 0, (uid, last)
        assert peak_rate[uid] > 0, (uid, dict(peak_rate))
    lines = [ln for ln in log_text(out, "coordinator").splitlines() if "fleet counters" in ln]
    assert lines and "swarm_dropped=" in lines[-1], lines


def test_a_forged_command_at_an_autopilot_is_announced_and_the_others_fly_on(flight, truth):
    """The vehicle a forged DO_SET_MODE took out of OFFBOARD: its daemon does not take it back
    and announces it at once (STANDBY heartbeat, CRITICAL STATUSTEXT the coordinator logs); the
    coordinator takes it out of the formation; the others keep r_s from it (the pair test above
    covers the whole flight) and finish the flight in formation without it."""
    out, rec, _, fleet = flight
    traj, summary = truth
    cmd = rec["phases"]["command"]
    edge = cmd["uav"]
    t0 = cmd["wall0"]
    daemon = log_lines(log_text(out, f"uav-{edge}"), t0, t0 + 30)
    released = [ln for ln in daemon if "vehicle left our control" in ln]
    assert released, daemon[-20:]
    coord = log_lines(log_text(out, "coordinator"), t0, t0 + 30)
    status = [ln for ln in coord if "UAV status" in ln and f"uav={edge}" in ln and "left our control" in ln]
    assert status, coord[-20:]
    assert "severity=2" in status[0], status[0]
    out_of_formation = [ln for ln in coord if "no longer under its daemon's control" in ln and f"uav_id={edge}" in ln]
    assert out_of_formation, coord[-20:]
    for uid in fleet.uavs:
        if uid != edge:
            assert not [ln for ln in log_lines(log_text(out, f"uav-{uid}"), t0, t0 + 30)
                        if "vehicle left our control" in ln], uid
    # It stays where the command caught it (POSCTL holds), the row flies on.
    after = [(t, ps) for t, ps in traj.items() if t >= cmd["sim1"] + 1.0 and edge in ps]
    assert after, "no truth after the command"
    x0 = after[0][1][edge][0]
    assert max(abs(ps[edge][0] - x0) for _, ps in after) < 1.0, "the released UAV held its place"
    others = [i for i in fleet.uavs if i != edge]
    assert all(after[-1][1][i][0] > x0 + 2.0 for i in others), after[-1]
    assert summary["formation_excluded_ids"] == [edge], summary["formation_excluded_ids"]
    print(f"forged command: UAV {edge} released; coordinator: {status[0].split('UAV status')[1].strip()}")


# ---------------------------------------------------------------------------------------------
# 6. The signed decoder: a coordinator of a small signed fleet of our own

def signed_fleet(tmp_path, key, name="fleet"):
    """A one-UAV signed fleet file whose coordinator and UAV 1 have free loopback ports."""
    base = free_udp_base(2)
    fleet = tmp_path / f"{name}.toml"
    fleet.write_text(
        "[fleet]\norigin_lat_deg = 47.397742\norigin_lon_deg = 8.545594\norigin_alt_m = 488.0\n"
        f'signing_key_hex = "{key.hex()}"\n[swarm]\ncoordinator_addr = "127.0.0.1:{base}"\n'
        "[barrier]\ncenter = [0.0, 0.0, 5.0]\nsize = [4.0, 12.0, 0.0]\n"
        f'[[uav]]\nid = 1\nlink = "udpout:127.0.0.1:9"\nswarm_addr = "127.0.0.1:{base + 1}"\n')
    return fleet, base


class SignedCoordinator:
    """`aviary coordinator` on a signed fleet file, up (its log says so), with a socket at UAV 1's
    address to send from."""

    def __init__(self, tmp_path, name, fleet, base):
        self.log_path = tmp_path / f"{name}.log"
        self.log = open(self.log_path, "w")
        self.base = base
        self.proc = subprocess.Popen([str(aviary_bin()), "coordinator", "--config", str(fleet)],
                                     stdout=self.log, stderr=subprocess.STDOUT,
                                     env={**os.environ, "RUST_LOG": "info"})
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", base + 1))
        end = deadline(15)
        while "coordinator up" not in self.log_path.read_text():
            if self.proc.poll() is not None or time.monotonic() >= end:
                self.stop()
                raise AssertionError(self.log_path.read_text())
            time.sleep(0.05)

    def send(self, frame):
        self.sock.sendto(frame, ("127.0.0.1", self.base))
        time.sleep(0.005)  # pacing, not synchronisation: one datagram at a time in the log

    def wait_drop_lines(self, n):
        """Every drop is logged (5 lines per reason before the rate limit)."""
        end = deadline(10)
        while self.log_path.read_text().count("swarm datagram dropped") < n:
            assert time.monotonic() < end, self.log_path.read_text()
            time.sleep(0.02)

    def stop(self):
        """Stops it; returns its final 'coordinator stopped' line."""
        self.sock.close()
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=15)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
            self.log.close()
        text = re.sub(r"\x1b\[[0-9;]*m", "", self.log_path.read_text())
        stopped = [ln for ln in text.splitlines() if "coordinator stopped" in ln]
        assert stopped, text
        return stopped[0]


def run_signed_coordinator(tmp_path, name, fleet, base, play, drop_lines):
    """Starts `aviary coordinator` on the fleet, calls play(send) once it is up (send(frame)
    sends from UAV 1's address), waits for `drop_lines` drop log lines, stops it and returns its
    final 'coordinator stopped' line."""
    c = SignedCoordinator(tmp_path, name, fleet, base)
    try:
        play(c.send)
        c.wait_drop_lines(drop_lines)
    finally:
        stopped = c.stop()
    return stopped


SIGNING_UNITS_PER_S = 100_000
PAST_TOLERANCE_S = 2.0  # mavframe::PAST_TOLERANCE
FUTURE_TOLERANCE_S = 1.0  # mavframe::FUTURE_TOLERANCE


def signing_now():
    """MAVLink 2 signing time now: 10 us units since 2015-01-01 UTC."""
    return int((time.time() - 1420070400) * SIGNING_UNITS_PER_S)


def wait_signing_clock_past(ts, timeout_s):
    """Bounded wait until our signing clock reads more than `ts`."""
    end = deadline(timeout_s)
    while signing_now() <= ts:
        assert time.monotonic() < end, "the clock did not move"
        time.sleep(0.01)


def signer(k, ts):
    m = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    if k is not None:
        m.signing.secret_key, m.signing.link_id, m.signing.sign_outgoing = k, 0, True
        m.signing.timestamp = ts
    return m


def state_frame_of(m):
    return mavlink.MAVLink_local_position_ned_message(1000, 0, 0, -5, 0, 0, 0).pack(m)


def fresh_frame(key):
    """A frame of UAV 1's stream stamped with our clock now."""
    return state_frame_of(signer(key, signing_now()))


def test_a_signed_coordinator_drops_unsigned_forged_replayed_and_far_future_frames(tmp_path):
    """Three frames each: unsigned, signed with another key, a replay of an accepted frame and
    one an hour ahead; then five fresh frames, all accepted (the far-future one locked nothing
    out). The coordinator's final counters say exactly that."""
    key = os.urandom(32)
    fleet, base = signed_fleet(tmp_path, key)

    def play(send):
        # Stamped once the coordinator is up: a new stream may not start before its start.
        now_ts = signing_now()
        good = signer(key, now_ts)
        captured = state_frame_of(good)
        frames = [captured] * 4  # the first one is accepted, then three replays
        frames += [state_frame_of(signer(key, now_ts + 3600 * SIGNING_UNITS_PER_S + i)) for i in range(3)]
        frames += [state_frame_of(good) for _ in range(5)]
        frames += [state_frame_of(signer(os.urandom(32), now_ts + i)) for i in range(3)]
        frames += [state_frame_of(signer(None, 0)) for _ in range(3)]
        for f in frames:
            send(f)

    stopped = run_signed_coordinator(tmp_path, "coordinator", fleet, base, play, 12)
    assert "received=6 " in stopped, stopped
    for r in ("unsigned=3", "bad_signature=3", "replay=3", "future_timestamp=3"):
        assert r in stopped, stopped
    print("signed coordinator:", stopped.split("coordinator stopped")[1])


def test_a_frame_captured_before_a_restart_is_refused_after_it(tmp_path):
    """A sender's frames over the 2.5 s before the coordinator stops, each accepted, are replayed
    to the coordinator as soon as it is up again: every one is refused as a replay, those still
    within the 2 s a frame may lag our clock too (a new stream may not start before the
    receiving process did), while a fresh frame of the same sender gets through."""
    key = os.urandom(32)
    fleet, base = signed_fleet(tmp_path, key)
    captured = []

    def capture(send):
        m = signer(key, 0)
        end = time.monotonic() + 2.5
        while time.monotonic() < end:
            m.signing.timestamp = max(m.signing.timestamp, signing_now())
            ts = m.signing.timestamp
            f = state_frame_of(m)
            captured.append((ts, f))
            send(f)
            time.sleep(0.1)

    first = run_signed_coordinator(tmp_path, "before", fleet, base, capture, 0)
    assert f"received={len(captured)} " in first and "dropped=none" in first, first
    ages = []

    def replay(send):
        now = signing_now()
        ages.extend((now - ts) / SIGNING_UNITS_PER_S for ts, _ in captured)
        for _, f in captured:
            send(f)
        send(fresh_frame(key))

    second = run_signed_coordinator(tmp_path, "after", fleet, base, replay, 5)
    young = [a for a in ages if a < PAST_TOLERANCE_S]
    assert young, f"the restart took longer than {PAST_TOLERANCE_S} s: replays aged {min(ages):.2f} s and more"
    assert "received=1 " in second and f"replay={len(captured)}" in second, second
    print(f"restart: {len(captured)} frames replayed aged {min(ages):.2f}-{max(ages):.2f} s "
          f"({len(young)} within the past window), all refused |", second.split("coordinator stopped")[1])


def test_a_frame_sent_to_one_receiver_is_refused_by_another_later(tmp_path):
    """Two coordinators of two fleets with the same key, both up before the sender's frame: the
    first accepts it; replayed to the second (which never heard that sender) once it is more than
    2 s old, it is refused as a replay, while a fresh frame of the same sender gets through."""
    key = os.urandom(32)
    fleet_a, base_a = signed_fleet(tmp_path, key, "fleet-a")
    fleet_b, base_b = signed_fleet(tmp_path, key, "fleet-b")
    b = SignedCoordinator(tmp_path, "second", fleet_b, base_b)
    try:
        a = SignedCoordinator(tmp_path, "first", fleet_a, base_a)
        try:
            frame_ts = signing_now()
            sent = state_frame_of(signer(key, frame_ts))
            a.send(sent)
        finally:
            stopped_a = a.stop()
        wait_signing_clock_past(frame_ts + int((PAST_TOLERANCE_S + 0.1) * SIGNING_UNITS_PER_S), 10)
        b.send(sent)
        b.send(fresh_frame(key))
        b.wait_drop_lines(1)
    finally:
        stopped_b = b.stop()
    assert "received=1 " in stopped_a and "dropped=none" in stopped_a, stopped_a
    assert "received=1 " in stopped_b and "replay=1" in stopped_b, stopped_b
    print("another receiver:", stopped_b.split("coordinator stopped")[1])


def test_a_frame_stamped_ahead_does_not_lock_its_stream_out(tmp_path):
    """A frame stamped 1.5 s ahead is refused and stores nothing: a fresh frame right after it is
    accepted. One stamped 0.8 s ahead (within the 1 s tolerance) is accepted; a fresh frame right
    after it looks like a replay, but once our clock passes its stamp (at most 1 s later) the
    sender's fresh frames are accepted again."""
    key = os.urandom(32)
    fleet, base = signed_fleet(tmp_path, key)
    waited = []

    def play(send):
        send(state_frame_of(signer(key, signing_now() + int(1.5 * SIGNING_UNITS_PER_S))))
        send(fresh_frame(key))
        ahead_ts = signing_now() + int(0.8 * SIGNING_UNITS_PER_S)
        send(state_frame_of(signer(key, ahead_ts)))
        send(fresh_frame(key))
        t0 = time.monotonic()
        wait_signing_clock_past(ahead_ts, FUTURE_TOLERANCE_S + 5)
        waited.append(time.monotonic() - t0)
        send(fresh_frame(key))

    stopped = run_signed_coordinator(tmp_path, "coordinator", fleet, base, play, 2)
    assert "received=3 " in stopped, stopped
    assert "future_timestamp=1" in stopped and "replay=1" in stopped, stopped
    assert waited[0] <= FUTURE_TOLERANCE_S, waited
    print(f"locked out {waited[0]:.2f} s by a frame 0.8 s ahead |", stopped.split("coordinator stopped")[1])
