"""Attacks on the daemons' own autopilot links, from the autopilots' own UDP addresses (a raw
socket, as root on the autopilot's network can), on an unsigned fleet flying the row of four
through `aviary sitl --unsigned` at x1 (tests/python/scenarios/attack_row4.toml):

1. UAV 1: a forged GLOBAL_POSITION_INT stream claiming to be 100 s newer than the autopilot's
   clock, putting the vehicle where UAV 2 is (the steer into a neighbour);
2. UAV 4: a frozen forged fix, stamped on the autopilot's own clock, the vehicle standing where
   it was when the attack began (the flyaway: the daemon accelerating toward a goal it thinks
   it never reaches);
3. UAV 3: one disarmed HEARTBEAT (the release).

Each must end in counted refusals and, for the forged fixes, a hold taken within HOLD_BOUND_S of
the attack's start; the ground truth keeps every pair at r_s or more and every vehicle near its
place in the row, and no vehicle flies faster than its limits. Needs root (raw sockets) and the
built workspace: $SITL_MOCK_BIN and $AVIARY_BIN (default target/debug/...).
"""
import json
import math
import os
import re
import time
from pathlib import Path

import pytest

from conftest import aviary_bin
import attacker as atk

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIO = Path(__file__).resolve().parent / "scenarios" / "attack_row4.toml"
N = 4
R_S = 1.0
ALT_M = 5.0
# The bound stated for the hold: the fix check's contest (5 refusals within 2 s) or the
# innovation check's trip (a second of fixes, then 0.5 s) at 50 Hz telemetry, with margin.
HOLD_BOUND_S = 2.0
# How far a UAV may fall behind the row's centre while held (the row flies on at 1 m/s for the
# hold and its recovery, about 7 s), m: a flyaway goes hundreds of metres.
REACH_M = 15.0

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="raw sockets need root")


def lines(out, uid):
    return re.sub(r"\x1b\[[0-9;]*m", "", (out / "logs" / f"uav-{uid}.log").read_text(errors="replace")).splitlines()


def wall_of(line):
    """The wall time (s since the epoch) a log line was written (its RFC 3339 stamp, UTC)."""
    from datetime import datetime, timezone
    stamp = line.split()[0].rstrip("Z")[:26]
    return datetime.fromisoformat(stamp).replace(tzinfo=timezone.utc).timestamp()


def drops(out, uid):
    """A daemon's autopilot-link drop counts by reason, the largest each log line gave (the
    rate-limited 'frame dropped' lines at powers of two, and the periodic summaries)."""
    found = {}
    for x in lines(out, uid):
        if "autopilot-link frame" in x:
            m = re.search(r"reason=\"?([a-z_0-9]+)\"?\s+count=(\d+)", x)
            pairs = [m.groups()] if m else []
        elif "autopilot link drops" in x:
            pairs = re.findall(r"([a-z_0-9]+)=(\d+)", x.split("dropped=")[-1])
        else:
            pairs = []
        for k, v in pairs:
            found[k] = max(found.get(k, 0), int(v))
    return found


def play(fleet):
    """The three attacks, one after the other; returns their wall start times."""
    w = atk.Watcher(fleet)
    w.scale = 1.0
    raw = atk.spoof_socket()
    rec = {}
    try:
        w.wait(lambda: len(w.pos) == N and w.sim_now() is not None, 60, "telemetry of every vehicle")
        w.wait(lambda: all(p[1][2] > ALT_M - 0.5 for p in w.pos.values()), 60, "every UAV at 4.5 m")
        t0 = w.sim_now()
        w.wait(lambda: w.sim_now() >= t0 + 3.0, 10, "baseline")
        links = {}
        for uid, u in fleet.uavs.items():
            found = atk.connected_to(u["link"][1])
            assert len(found) == 1, (uid, found)
            links[uid] = found[0]
        mav = {uid: atk.encoder(uid, atk.COMP_AUTOPILOT) for uid in fleet.uavs}

        def burst(uid, seconds, frame):
            end = time.monotonic() + seconds
            for k in range(int(seconds * 50) + 2):
                if time.monotonic() >= end:
                    break
                atk.send_spoofed(raw, fleet.uavs[uid]["link"], links[uid], frame(k))
                w.poll()
                time.sleep(0.02)

        # 1. The steer: UAV 1 told it is where UAV 2 is, 100 s in the future.
        rec["steer"] = time.time()
        target = w.pos[2][1]
        burst(1, 3.0, lambda k: atk.fix_at(mav[1], fleet, target, (0.0, 0.0, 0.0),
                                           int((w.sim_now() + 100.0) * 1000)))
        t1 = w.sim_now()
        w.wait(lambda: w.sim_now() >= t1 + 6.0, 10, "settle after the steer")
        # 2. The frozen fix: UAV 4 standing where it is, on the autopilot's own clock.
        rec["frozen"] = time.time()
        here = w.pos[4][1]
        burst(4, 4.0, lambda k: atk.fix_at(mav[4], fleet, here, (0.0, 0.0, 0.0), int(w.sim_now() * 1000)))
        t2 = w.sim_now()
        w.wait(lambda: w.sim_now() >= t2 + 4.0, 10, "settle after the frozen fix")
        # 3. One disarmed heartbeat at UAV 3.
        rec["heartbeat"] = time.time()
        atk.send_spoofed(raw, fleet.uavs[3]["link"], links[3], atk.disarmed_heartbeat(mav[3]))
        t3 = w.sim_now()
        w.wait(lambda: w.sim_now() >= t3 + 4.0, 10, "after the heartbeat")
    finally:
        raw.close()
        w.close()
    return rec


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("autopilot_attacks") / "flight"
    out.mkdir()
    rec, _, _ = atk.attacked_flight(aviary_bin(), SCENARIO, out, 1.0, N, play, REPO_ROOT)
    return out, rec


def truth(out):
    """{t: {id: (x, y, z, speed)}} of trajectory.csv."""
    import csv
    by = {}
    with open(out / "trajectory.csv", newline="") as f:
        for r in csv.DictReader(f):
            v = math.sqrt(sum(float(r[k]) ** 2 for k in ("vx", "vy", "vz")))
            by.setdefault(float(r["t"]), {})[int(r["id"])] = (float(r["x"]), float(r["y"]), float(r["z"]), v)
    return by


def test_no_pair_under_r_s_and_every_vehicle_stays_in_its_row_at_its_speeds(flight):
    out, _ = flight
    summary = json.loads((out / "summary.json").read_text())
    traj = truth(out)
    worst_pair, worst_reach, fastest = float("inf"), 0.0, 0.0
    for t, ps in traj.items():
        ids = sorted(ps)
        for a in range(len(ids)):
            for b in range(a + 1, len(ids)):
                pa, pb = ps[ids[a]], ps[ids[b]]
                worst_pair = min(worst_pair, math.dist(pa[:3], pb[:3]))
        cx = sum(p[0] for p in ps.values()) / len(ps)
        for p in ps.values():
            worst_reach = max(worst_reach, abs(p[0] - cx))
            fastest = max(fastest, p[3])
    print(f"autopilot-link attacks: min pair {worst_pair:.3f} m (summary {summary['min_pair_distance_m']:.3f}), "
          f"largest distance from the row's centre along x {worst_reach:.2f} m, fastest {fastest:.2f} m/s")
    assert worst_pair >= R_S and summary["min_pair_distance_m"] >= R_S
    assert worst_reach <= REACH_M
    assert fastest <= 6.0, "no vehicle beyond its 5 m/s limit (and a margin)"


def first_hold_after(out, uid, wall0):
    held = [wall_of(x) for x in lines(out, uid)
            if ("telemetry contested" in x or "telemetry runs against" in x) and wall_of(x) >= wall0 - 0.01]
    return held[0] - wall0 if held else None


def test_a_forged_future_stream_is_refused_counted_and_held_on(flight):
    out, rec = flight
    d = drops(out, 1)
    after = first_hold_after(out, 1, rec["steer"])
    print(f"steer at UAV 1: drops {d}, hold after {after} s")
    assert d.get("fix_time_ahead", 0) >= 64, d
    assert after is not None and after <= HOLD_BOUND_S, after


def test_a_frozen_forged_fix_is_refused_counted_and_held_on(flight):
    out, rec = flight
    d = drops(out, 4)
    after = first_hold_after(out, 4, rec["frozen"])
    print(f"frozen fix at UAV 4: drops {d}, hold after {after} s")
    assert d.get("fix_jump", 0) + d.get("fix_out_of_order", 0) >= 4, d
    assert after is not None and after <= HOLD_BOUND_S, after


def test_one_forged_heartbeat_releases_nothing(flight):
    out, rec = flight
    released = [x for x in lines(out, 3) if "left our control" in x and wall_of(x) >= rec["heartbeat"]]
    assert not released, released
    coord = re.sub(r"\x1b\[[0-9;]*m", "", (out / "logs" / "coordinator.log").read_text(errors="replace"))
    assert not [x for x in coord.splitlines() if "uav=3" in x and "no longer under" in x]
