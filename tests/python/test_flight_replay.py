"""tools/flight_replayer.py against a real recording: a short `aviary sitl` flight
(tests/python/replay_flight.toml, 4 UAVs past a pole, x4), one UAV of it replayed into a fresh
`aviary uav` daemon.

- the replay reproduces the recorded setpoints within the tolerance over a real stretch of
  formation flight, with the start-up commands answered as recorded;
- the same recording replayed into a daemon with half the velocity gain is reported as a mismatch;
- a fleet with a signing key (swarm and autopilot links): the replayer re-signs every frame and
  the daemon accepts them;
- bad input exits 2; the comparison itself (pure) on made-up setpoints.

Needs the built workspace: $AVIARY_BIN (default target/debug/aviary) and sitl_mock beside it or
$SITL_MOCK_BIN.
"""
import importlib.util
import json
import math
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from conftest import aviary_bin

REPO_ROOT = Path(__file__).resolve().parents[2]
REPLAYER = REPO_ROOT / "tools" / "flight_replayer.py"
SCENARIO = Path(__file__).resolve().parent / "replay_flight.toml"
TIME_SCALE = 4.0
UAV = 2
# Deadlines (wall s): the flight is 35 simulated s, about 9 s of wall time at x4.
RECORD_TIMEOUT_S = 90
REPLAY_TIMEOUT_S = 90


def load_replayer():
    spec = importlib.util.spec_from_file_location("flight_replayer", REPLAYER)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


fr = load_replayer()


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay-rec")
    proc = subprocess.run(
        [str(aviary_bin()), "sitl", str(SCENARIO), "--out", str(out), "--time-scale", str(TIME_SCALE),
         # Unsigned, so the signed-replay test below shows the replayer signing an unsigned
         # recording afresh (aviary sitl signs by default).
         "--no-plots", "--unsigned"],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=RECORD_TIMEOUT_S,
    )
    # 1 = the flight ran but failed its formation checks: still a recording to replay.
    assert proc.returncode in (0, 1) and (out / "summary.json").is_file(), proc.stdout + proc.stderr
    assert (out / "tlogs" / f"uav-{UAV}.tlog").is_file() and (out / "fleet.toml").is_file()
    return out


def replay(rec_dir: Path, work: Path, *extra: str):
    """Runs the replayer; returns (exit code, report or None, output)."""
    report = work / "report.json"
    proc = subprocess.run(
        [sys.executable, str(REPLAYER), str(rec_dir), "--uav", str(UAV), "--aviary-bin", str(aviary_bin()),
         "--work", str(work), "--out", str(report), *extra],
        capture_output=True, text=True, timeout=REPLAY_TIMEOUT_S,
    )
    data = json.loads(report.read_text()) if report.is_file() else None
    return proc.returncode, data, proc.stdout + proc.stderr


def fleet_variant(rec_dir: Path, path: Path, old: str, new: str) -> Path:
    text = (rec_dir / "fleet.toml").read_text()
    assert old in text, f"{old!r} not in the recorded fleet file"
    path.write_text(text.replace(old, new, 1))
    return path


def test_replay_reproduces_the_recorded_setpoints(recording, tmp_path):
    code, rep, out = replay(recording, tmp_path)
    assert code == 0, out
    assert rep["passed"], rep["comparison"]["failures"]
    c = rep["comparison"]
    # The recording's own clock: the stack ran at x4, and so did the replay.
    assert abs(rep["recorded_time_scale"] - TIME_SCALE) < 0.01, rep["recorded_time_scale"]
    # A real stretch of formation flight: 20+ s at 50 Hz after the climb, nearly every recorded
    # tick with a replayed partner.
    t0, t1 = rep["window_s"]
    assert t1 - t0 >= 20.0, rep["window_s"]
    assert c["compared"] >= 1000 and c["coverage"] >= 0.95, c
    assert c["kind_mismatch"] == 0, c
    d, tol = c["diff_norm_mps2"], c["tolerance"]
    assert d["p95"] <= tol["p95_mps2"] and d["max"] <= tol["max_mps2"], d
    # ... while the vehicle moved: flew along the track at formation height.
    moved = rep["vehicle_recorded"]
    assert moved["displacement_m"] >= 15.0 and moved["height_range_m"][0] >= 3.5, moved
    # The replayed daemon saw the same flight (its own states follow the replayed telemetry).
    again = rep["vehicle_replayed"]
    assert abs(again["displacement_m"] - moved["displacement_m"]) < 0.5, (again, moved)
    # The start-up went as recorded: telemetry request, OFFBOARD and arm answered live.
    cmds = rep["commands"]
    assert cmds["answered_as_recorded"] >= 3 and not cmds["not_in_recording"], cmds
    assert rep["daemon_exit_code"] == 0, rep["daemon_exit_code"]


def test_a_hosted_daemon_on_a_multicast_group_replays_from_its_hosts_group_tlog(tmp_path):
    # All four daemons in one process on a multicast group: the host hears the group once and
    # records it once (uav-host-1-4.tlog); each daemon's own tlog holds none of the others'
    # frames. The replayer merges the two and the replay (over unicast) reproduces the flight.
    out = tmp_path / "hosted"
    proc = subprocess.run(
        [str(aviary_bin()), "sitl", str(SCENARIO), "--out", str(out), "--time-scale", str(TIME_SCALE),
         "--no-plots", "--unsigned", "--uav-processes", "1", "--swarm-transport", "multicast"],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=RECORD_TIMEOUT_S,
    )
    assert proc.returncode in (0, 1) and (out / "summary.json").is_file(), proc.stdout + proc.stderr
    host = out / "tlogs" / "uav-host-1-4.tlog"
    assert host.is_file(), sorted(p.name for p in (out / "tlogs").iterdir())
    from aviary_replay.recording import Recording  # on the path once the replayer is loaded
    rec = Recording(out / "tlogs" / f"uav-{UAV}.tlog", UAV)
    assert not rec.swarm, "the group's frames are in the host's tlog, not in each daemon's"
    merged = Recording(out / "tlogs" / f"uav-{UAV}.tlog", UAV, [host])
    senders = {f.src[0] for f in merged.swarm}
    assert {1, 3, 4, 250} <= senders and UAV not in senders, senders
    assert [f.t_wall_s for f in merged.frames] == sorted(f.t_wall_s for f in merged.frames)
    code, rep, log = replay(out, tmp_path / "work")
    assert code == 0, log
    assert rep["passed"], rep["comparison"]["failures"]
    assert rep["comparison"]["compared"] >= 1000, rep["comparison"]
    # The replay ran over unicast: every frame the daemon took in came from the replayer.
    swarm = tomllib.loads((tmp_path / "work" / "replay-fleet.toml").read_text())["swarm"]
    assert swarm["transport"] == "unicast" and "group_addr" not in swarm, swarm


def test_a_daemon_with_other_gains_is_reported_as_a_mismatch(recording, tmp_path):
    fleet = fleet_variant(recording, tmp_path / "half-kv.toml", "kv = [5.0, 5.0, 5.0]", "kv = [2.5, 2.5, 2.5]")
    code, rep, out = replay(recording, tmp_path / "work", "--fleet", str(fleet))
    assert code == 1, out
    c = rep["comparison"]
    assert not rep["passed"] and c["failures"], c
    # The same flight was compared: the difference is the daemon's, not missing data.
    assert c["compared"] >= 1000 and c["coverage"] >= 0.95, c
    assert c["diff_norm_mps2"]["p95"] > 2 * c["tolerance"]["p95_mps2"], c["diff_norm_mps2"]
    assert "MISMATCH" in out


def test_signed_fleet_is_replayed_with_fresh_signatures(recording, tmp_path):
    # The recording is unsigned (--unsigned); the replay daemon gets a key on both links, so every frame must
    # be re-signed with timestamps it accepts (an unsigned or stale one is dropped).
    key = "5a" * 32
    fleet = fleet_variant(recording, tmp_path / "signed.toml", "sign_autopilot_links = false",
                          f'sign_autopilot_links = true\nsigning_key_hex = "{key}"')
    code, rep, out = replay(recording, tmp_path / "work", "--fleet", str(fleet))
    assert code == 0, out
    assert rep["comparison"]["compared"] >= 1000, rep["comparison"]
    log = (tmp_path / "work" / f"uav-{UAV}.log").read_text()
    assert "signed=true" in re.sub(r"\x1b\[[0-9;]*m", "", log), log[:2000]


def test_bad_input_exits_2(recording, tmp_path):
    def run(*args):
        return subprocess.run([sys.executable, str(REPLAYER), *args, "--aviary-bin", str(aviary_bin())],
                              capture_output=True, text=True, timeout=60)

    p = run(str(tmp_path / "nothing-here"), "--uav", "1")
    assert p.returncode == 2 and "no such file" in p.stderr, p.stderr
    p = run(str(recording), "--uav", "9")
    assert p.returncode == 2 and "no [[uav]] with id 9" in p.stderr, p.stderr
    # A tlog without that daemon's frames.
    bad = tmp_path / "bad"
    (bad / "tlogs").mkdir(parents=True)
    shutil.copy(recording / "fleet.toml", bad / "fleet.toml")
    (bad / "tlogs" / f"uav-{UAV}.tlog").write_bytes(b"\x00" * 64)
    p = run(str(bad), "--uav", str(UAV))
    assert p.returncode == 2 and "no MAVLink frames" in p.stderr, p.stderr
    p = run(str(recording), "--uav", str(UAV), "--tolerance", "-1")
    assert p.returncode == 2, p.stderr


def test_replay_fleet_file_round_trips_and_points_at_the_replayer(recording):
    fleet = tomllib.loads((recording / "fleet.toml").read_text())
    assert tomllib.loads(fr.toml_dump(fleet)) == fleet
    out = fr.replay_fleet(fleet, UAV, 40001, 40002, {i: 41000 + i for i in (1, 3, 4)}, 40003)
    again = tomllib.loads(fr.toml_dump(out))
    me = next(u for u in again["uav"] if u["id"] == UAV)
    assert me["link"] == "udpout:127.0.0.1:40001" and me["swarm_addr"] == "127.0.0.1:40002"
    assert again["swarm"]["coordinator_addr"] == "127.0.0.1:40003"
    assert {u["id"]: u["swarm_addr"] for u in again["uav"] if u["id"] != UAV} == \
        {i: f"127.0.0.1:{41000 + i}" for i in (1, 3, 4)}
    # Nothing else changed.
    for section in ("control", "limits", "rates", "timeouts", "barrier", "obstacles", "fleet"):
        assert again[section] == fleet[section], section


def sp(t, a):
    return fr.Setpoint(t, fr.ACCEL_ONLY, tuple(a), (0.0, 0.0, 0.0))


def ramp(n, period=0.02, slope=1.0):
    """Setpoints of a steadily growing east acceleration (slope m/s^2 per s)."""
    return [sp(i * period + 0.002, (0.0, slope * i * period, 0.0)) for i in range(n)]


def test_comparison_passes_identical_and_one_tick_shifted_setpoints():
    rec = ramp(500)
    same = fr.compare(rec, rec, (1.0, 9.0), 0.02, 0.01, 0.05, 0.95)
    assert same["passed"] and same["diff_norm_mps2"]["max"] == 0.0 and same["identical_fraction"] == 1.0
    # The replay's ticks see each input one tick later: the nearest setpoint differs by one step
    # of the ramp, the tick before matches exactly.
    late = [sp(s.tau_s + 0.001, rec[i - 1].acc_ned) for i, s in enumerate(rec) if i > 0]
    r = fr.compare(rec, late, (1.0, 9.0), 0.02, 0.01, 0.05, 0.95)
    assert r["passed"], r["failures"]
    assert math.isclose(r["nearest_diff_norm_mps2"]["p50"], 0.02, rel_tol=1e-6)
    assert r["diff_norm_mps2"]["max"] < 1e-12


def test_comparison_fails_on_offsets_gaps_and_other_kinds():
    rec = ramp(500)
    off = [sp(s.tau_s, (s.acc_ned[0] + 0.3, s.acc_ned[1], s.acc_ned[2])) for s in rec]
    r = fr.compare(rec, off, (1.0, 9.0), 0.02, 0.1, 1.0, 0.95)
    assert not r["passed"] and any("p95" in f for f in r["failures"]), r["failures"]
    assert math.isclose(r["diff_abs_mps2"]["north"]["p50"], 0.3, rel_tol=1e-5)
    spike = list(rec)
    for i in (249, 250, 251):  # 2 m/s^2 off for three ticks: a difference, not a switch
        spike[i] = sp(rec[i].tau_s, (0.0, rec[i].acc_ned[1] + 2.0, 0.0))
    r = fr.compare(rec, spike, (1.0, 9.0), 0.02, 0.1, 1.0, 0.95)
    assert not r["passed"] and any("max" in f for f in r["failures"]), r["failures"]
    half = rec[::2] + rec[1:250:2]
    r = fr.compare(rec, [s for s in rec if not 3.0 < s.tau_s < 6.0], (1.0, 9.0), 0.02, 0.1, 1.0, 0.95)
    assert not r["passed"] and r["coverage"] < 0.95, r
    assert fr.compare(rec, half, (1.0, 9.0), 0.02, 0.1, 1.0, 0.95)["passed"]  # every other tick is enough
    hold = [fr.Setpoint(s.tau_s, 0x0DC7, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) for s in rec]
    r = fr.compare(rec, hold, (1.0, 9.0), 0.02, 0.1, 1.0, 0.95)
    assert not r["passed"] and r["kind_mismatch"] > 0, r


def test_a_late_tick_after_a_stall_is_compared_with_what_it_could_have_seen():
    # A step in the recorded acceleration (a switch, e.g. an obstacle coming into range) while
    # the replayed daemon stalled for 5 ticks: its late tick still computes on the old inputs.
    rec = [sp(0.002 + 0.02 * i, (0.0, 2.0 if i >= 250 else -1.0, 0.0)) for i in range(500)]
    stalled = [s for i, s in enumerate(rec) if not 247 <= i <= 251]
    stalled.append(sp(rec[251].tau_s + 0.001, (0.0, -1.0, 0.0)))  # late, pre-step value
    r = fr.compare(rec, stalled, (1.0, 9.0), 0.02, 0.1, 1.0, 0.95)
    assert r["passed"] and r["replay_stalls"] == 1, r
    assert r["nearest_diff_norm_mps2"]["max"] == pytest.approx(3.0)
    # The same value without the stall before it, well after the step, is a real difference.
    wrong = list(rec)
    wrong[265] = sp(rec[265].tau_s, (0.0, -1.0, 0.0))
    r = fr.compare(rec, wrong, (1.0, 9.0), 0.02, 0.1, 1.0, 0.95)
    assert not r["passed"] and r["diff_norm_mps2"]["max"] == pytest.approx(3.0), r


def test_ticks_at_a_switch_of_the_law_are_left_out_but_counted():
    # The recording flips by 10 m/s^2 for 6 ticks (a field-of-view or detection-range edge);
    # the replay does not: which side of a switch a tick falls on is not reproducible.
    rec = [sp(0.002 + 0.02 * i, (0.0, 5.0, 0.0)) for i in range(1000)]
    blink = [sp(s.tau_s, (0.0, -5.0, 0.0)) if 300 <= i < 306 else s for i, s in enumerate(rec)]
    r = fr.compare(blink, rec, (1.0, 19.0), 0.02, 0.1, 1.0, 0.95)
    assert r["passed"], r["failures"]
    assert r["switches"] == {"recorded": 2, "replayed": 0}
    assert 6 <= r["switch_excluded"] <= 16, r["switch_excluded"]
    # Switching all the time is not an excuse: too many unjudged ticks fail.
    chatter = [sp(s.tau_s, (0.0, -5.0, 0.0)) if i % 20 < 3 else s for i, s in enumerate(rec)]
    r = fr.compare(rec, chatter, (1.0, 19.0), 0.02, 0.1, 1.0, 0.95)
    assert not r["passed"] and any("switch" in f for f in r["failures"]), r["failures"]


def test_setpoints_computed_on_late_inputs_are_left_out_and_counted():
    rec = ramp(500)
    odd = [sp(s.tau_s, (0.0, s.acc_ned[1] + (2.0 if 4.0 <= s.tau_s <= 4.2 else 0.0), 0.0)) for s in rec]
    # An input due at 3.99 s reached the replayed daemon at 4.25 s: those ticks are not judged.
    r = fr.compare(rec, odd, (1.0, 9.0), 0.02, 0.1, 1.0, 0.95, late_inputs=[(3.99, 4.25), (5.0, 5.005)])
    assert r["passed"] and r["late_input_excluded"] == 13, r
    assert not fr.compare(rec, odd, (1.0, 9.0), 0.02, 0.1, 1.0, 0.95)["passed"]
    # Most of the flight on late inputs: too poorly timed to judge.
    r = fr.compare(rec, rec, (1.0, 9.0), 0.02, 0.1, 1.0, 0.95, late_inputs=[(1.0, 6.0)])
    assert not r["passed"] and "too poor" in " ".join(r["failures"]), r
