#!/usr/bin/env python3
"""Replay one UAV of a recorded `aviary sitl` flight into a fresh `aviary uav` daemon and check
that it commands the same accelerations.

    python3 tools/flight_replayer.py DIR --uav N [--aviary-bin PATH] [--time-scale K]
                                     [--tolerance P95[,MAX]] [--out REPORT.json]

DIR is the output folder of `aviary sitl SCENARIO --out DIR`: DIR/tlogs/uav-N.tlog holds both
links of daemon N (its autopilot link and its swarm link), DIR/fleet.toml the fleet file it flew.
The frames are split by sender:

- from (N, 1) (any component of system N but 191): what the autopilot sent (HEARTBEAT,
  telemetry, COMMAND_ACK, ...);
- from (N, 191): what the daemon sent (0x0C3F acceleration setpoints and COMMAND_LONGs on the
  autopilot link, its states and heartbeats on the swarm link): the reference;
- from anyone else: what the swarm sent it (other daemons' states and heartbeats, the
  coordinator's goals and heartbeats, obstacles).

The replayer writes a replay fleet file (a copy of the fleet file with UAV N's `link` set to
`udpout:` a UDP socket of the replayer, its `swarm_addr` port 0 (the daemon's first swarm frame
tells the replayer where it is), and the coordinator's and
every other UAV's `swarm_addr` sockets of the replayer; nothing else changes), starts
`aviary uav --config REPLAY.toml --id N --time-scale K`, and plays the flight controller, the other
daemons and the coordinator:

- time: the recorded tlog times are wall-clock; the daemon's own clock (`time_boot_ms` of its
  setpoints, fitted against their tlog times) gives the recording's time scale and the
  daemon-clock time at which the recorded daemon took in every frame. Each frame is sent when the
  new daemon's clock reads that time: the replay is anchored on the daemon's first frame, then on
  its setpoints (the earliest arrival of `time_boot_ms`, a lower envelope). With --time-scale K
  other than the recording's, the schedule is stretched so that simulated time is the same;
- autopilot frames are sent at their recorded times, except COMMAND_ACKs: each COMMAND_LONG the
  daemon sends is answered the way the recording answered the same command (the k-th send of a
  command with the same parameters gets the k-th recorded answer, with its recorded delay; no
  answer if the recording had none), so the start-up (stream, OFFBOARD, arm, climb) and the
  shutdown go as recorded even when the new daemon's commands are a poll tick off;
- swarm frames are forwarded as recorded from the socket standing for their sender; when the
  replay fleet has `signing_key_hex`, they are re-signed with fresh timestamps (the daemon drops
  replays: a stream's timestamps must increase and start at most a minute before the newest
  known), and so are the autopilot frames with `sign_autopilot_links`.

Comparison, over the formation flight: from when the UAV first reaches 80 % of its take-off
height after it was engaged (the first autopilot HEARTBEAT armed in OFFBOARD (PX4) / GUIDED
(ArduPilot)) to --end-margin-s before the recording's last acceleration setpoint (the shutdown);
the take-off itself is reported apart and not judged. Each replayed setpoint there is compared
with the recorded ones of the tick before, the same tick and the tick after (within 1.5 control
periods on the daemon clock; both daemons tick on the same grid from their start; after a stall
of either daemon, with those since its previous tick), and the smallest difference counts: the
norm of the acceleration difference, m/s^2 (per axis, NED, in the report too, with the
difference to the nearest recorded setpoint for reference). A one-tick shift is what a telemetry
sample arriving on the other side of a tick, or a tick running late, does to an otherwise
identical computation; what remains is a real difference. Setpoints the new daemon computed while
one of its inputs reached it more than half a period later than it reached the recorded daemon
(the replayer or the daemon was not scheduled: seen in the new daemon's own tlog) are left out
and counted. The replay passes when the p95 and the max of the difference are within
--tolerance, at least --min-coverage of the recorded setpoints have a replayed one within a
control period, at most a quarter of the setpoints were left out, and the setpoint kinds
(acceleration vs zero-velocity hold) agree.

The report (--out) also holds the take-off comparison, the distance flown, the commands and how
they were answered, the replay's timing (send lateness, the new daemon's clock fit, and how much
later than the recorded daemon it took in its inputs, from its own tlog in --work).

Exit status: 0 the replay matches, 1 it does not (or the daemon died), 2 bad input (missing or
unreadable recording, too short a flight, unknown UAV, no daemon binary, a fleet file the daemon
rejects).
"""
import argparse
import bisect
import gc
import heapq
import json
import math
import os
import re
import select
import signal
import socket
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
try:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402
except ImportError:
    sys.exit("flight_replayer: needs pymavlink: pip install pymavlink "
             "(or use .venv/bin/python after bash scripts/test.sh)")

EXIT_PASS, EXIT_MISMATCH, EXIT_BAD_INPUT = 0, 1, 2
COMP_ONBOARD = 191
ACCEL_ONLY = 0x0C3F
ARMED_FLAG = 128
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
PX4_MAIN_OFFBOARD = 6
COPTER_GUIDED = 4
SIGNING_EPOCH_S = 1420070400
# Defaults of the comparison; README "Flight replay (pymavlink)" says how they were chosen.
DEFAULT_TOL_P95 = 0.1
DEFAULT_TOL_MAX = 1.0
DEFAULT_MIN_COVERAGE = 0.95
DEFAULT_MIN_SETPOINTS = 250
DEFAULT_END_MARGIN_S = 0.5
REPO_ROOT = Path(__file__).resolve().parents[1]


class BadInput(Exception):
    """The recording, fleet file or options cannot be replayed (exit 2)."""


# ---------------------------------------------------------------------------------------------
# .tlog reading


def frame_len(b, i):
    """Length of the MAVLink frame starting at b[i], or None if it is not there whole."""
    if i >= len(b):
        return None
    if b[i] == 0xFE:
        n = 6 + b[i + 1] + 2 if i + 1 < len(b) else None
    elif b[i] == 0xFD:
        if i + 2 >= len(b):
            return None
        n = 10 + b[i + 1] + 2 + (13 if b[i + 2] & 1 else 0)
    else:
        return None
    return n if n is not None and i + n <= len(b) else None


def read_tlog(path):
    """[(t_us, frame bytes)] of a .tlog (8-byte big-endian µs, then a frame), to the first
    incomplete record."""
    data = Path(path).read_bytes()
    out, i = [], 0
    while i + 8 <= len(data):
        t = int.from_bytes(data[i:i + 8], "big")
        n = frame_len(data, i + 8)
        if n is None:
            break
        out.append((t, data[i + 8:i + 8 + n]))
        i += 8 + n
    return out


def new_codec(sysid=0, compid=0):
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    return mav


@dataclass
class Frame:
    t_wall_s: float
    src: tuple
    msg: object
    raw: bytes
    tau_s: float = 0.0  # the recording daemon's clock when it sent / received the frame

    @property
    def type(self):
        return self.msg.get_type()


@dataclass
class Setpoint:
    tau_s: float
    mask: int
    acc_ned: tuple
    vel_ned: tuple


def setpoint_of(msg):
    return Setpoint(msg.time_boot_ms / 1000.0, msg.type_mask, (msg.afx, msg.afy, msg.afz),
                    (msg.vx, msg.vy, msg.vz))


def linear_fit(xs, ys):
    """Least squares y = a + b x; returns (a, b, rms residual)."""
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    sxy = sum((x - mx) * (y - my) for x, y in zip(xs, ys))
    b = sxy / sxx
    a = my - b * mx
    rms = math.sqrt(sum((y - a - b * x) ** 2 for x, y in zip(xs, ys)) / n)
    return a, b, rms


def clock_fit(pairs):
    """From (wall s, daemon clock s) pairs of sent frames: (time scale K, wall time of daemon
    clock 0, rms of the fit in daemon seconds). K is the least-squares slope; the origin is the
    lower envelope min(wall - tau / K): a frame is logged or received after its time stamp was
    taken (and time_boot_ms is truncated to the ms), never before, so the earliest one is closest."""
    w0 = pairs[0][0]
    a, k, rms = linear_fit([w - w0 for w, _ in pairs], [tau for _, tau in pairs])
    return k, min(w - tau / k for w, tau in pairs), rms


class Recording:
    """One daemon's tlog, split by sender and put on the recorded daemon's clock."""

    def __init__(self, tlog_path, uav_id):
        self.uav = uav_id
        self.undecodable = 0
        self.frames = []
        codec = new_codec()
        try:
            records = read_tlog(tlog_path)
        except OSError as e:
            raise BadInput(f"{tlog_path}: cannot read: {e.strerror}") from e
        for t_us, raw in records:
            try:
                msg = codec.decode(bytearray(raw))
            except Exception:  # noqa: BLE001 - pymavlink raises MAVError and struct errors
                self.undecodable += 1
                continue
            self.frames.append(Frame(t_us / 1e6, (msg.get_srcSystem(), msg.get_srcComponent()), msg, raw))
        if not self.frames:
            raise BadInput(f"{tlog_path}: no MAVLink frames")
        self.daemon = [f for f in self.frames if f.src == (uav_id, COMP_ONBOARD)]
        self.autopilot = [f for f in self.frames if f.src[0] == uav_id and f.src[1] != COMP_ONBOARD]
        self.swarm = [f for f in self.frames if f.src[0] != uav_id]
        sps = [f for f in self.daemon if f.type == "SET_POSITION_TARGET_LOCAL_NED"]
        if len(sps) < 10:
            raise BadInput(f"{tlog_path}: only {len(sps)} setpoints from the daemon of UAV {uav_id} "
                           f"(sender ({uav_id}, {COMP_ONBOARD})): not a recording of that daemon")
        if not self.autopilot:
            raise BadInput(f"{tlog_path}: no frame from UAV {uav_id}'s autopilot")
        self.time_scale, self.w0, self.fit_rms_s = clock_fit([(f.t_wall_s, f.msg.time_boot_ms / 1000.0) for f in sps])
        if not (0.0 < self.time_scale <= 1000.0) or self.fit_rms_s > 0.05:
            raise BadInput(f"{tlog_path}: the daemon's setpoint times do not follow one clock "
                           f"(scale {self.time_scale:.3f}, rms {self.fit_rms_s:.3f} s)")
        for f in self.frames:
            f.tau_s = (f.t_wall_s - self.w0) * self.time_scale
        self.setpoints = [setpoint_of(f.msg) for f in sps]
        self.states = [f for f in self.daemon if f.type == "LOCAL_POSITION_NED"]
        self.engaged_s = self._engaged()
        accel = [s.tau_s for s in self.setpoints if s.mask == ACCEL_ONLY]
        self.last_accel_s = accel[-1] if accel else None
        self.answers = self._answers()

    def _engaged(self):
        """Daemon clock of the first autopilot HEARTBEAT armed in OFFBOARD / GUIDED."""
        for f in self.autopilot:
            if f.type != "HEARTBEAT" or not f.msg.base_mode & ARMED_FLAG:
                continue
            m = f.msg
            if m.autopilot == MAV_AUTOPILOT_PX4 and (m.custom_mode >> 16) & 0xFF == PX4_MAIN_OFFBOARD:
                return f.tau_s
            if m.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA and m.custom_mode == COPTER_GUIDED:
                return f.tau_s
        return None

    def _answers(self):
        """For every command key, in order of sending: the recorded answers (ACK frames with their
        delay after the command, s of daemon clock), until the next send of the same command."""
        out = {}
        seq = self.autopilot + [f for f in self.daemon if f.type in ("COMMAND_LONG", "COMMAND_INT")]
        seq.sort(key=lambda f: f.t_wall_s)
        open_cmd = {}  # command id -> answer list being filled
        for f in seq:
            if f.src == (self.uav, COMP_ONBOARD):
                answers = []
                out.setdefault(command_key(f.msg), []).append(answers)
                open_cmd[f.msg.command] = (f.tau_s, answers)
            elif f.type == "COMMAND_ACK" and f.msg.command in open_cmd:
                tau, answers = open_cmd[f.msg.command]
                answers.append((max(0.0, f.tau_s - tau), f))
        return out


def command_key(msg):
    params = tuple("nan" if math.isnan(p) else round(p, 4) for p in
                   (msg.param1, msg.param2, msg.param3, msg.param4))
    return (msg.get_type(), msg.command, params)


# ---------------------------------------------------------------------------------------------
# The replay fleet file


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def toml_key(k):
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def toml_dump(d, prefix=""):
    """A TOML document for a tomllib-parsed dict (tables and arrays of tables as sections)."""
    def is_table_array(v):
        return isinstance(v, list) and v and all(isinstance(x, dict) for x in v)
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in d.items()
             if not isinstance(v, dict) and not is_table_array(v)]
    for k, v in d.items():
        if isinstance(v, dict):
            lines += ["", f"[{prefix}{toml_key(k)}]", toml_dump(v, f"{prefix}{toml_key(k)}.")]
    for k, v in d.items():
        if is_table_array(v):
            for item in v:
                lines += ["", f"[[{prefix}{toml_key(k)}]]", toml_dump(item, f"{prefix}{toml_key(k)}.")]
    return "\n".join(lines).strip("\n") + ("\n" if not prefix else "")


def udp_socket():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def replay_fleet(fleet, uav_id, ap_port, daemon_swarm_port, peer_ports, coord_port):
    """The fleet dict with UAV uav_id's links on the replayer's sockets."""
    fleet = json.loads(json.dumps(fleet))  # deep copy (plain TOML data)
    fleet["swarm"]["coordinator_addr"] = f"127.0.0.1:{coord_port}"
    for u in fleet["uav"]:
        if u["id"] == uav_id:
            u["link"] = f"udpout:127.0.0.1:{ap_port}"
            u["swarm_addr"] = f"127.0.0.1:{daemon_swarm_port}"
        else:
            u["swarm_addr"] = f"127.0.0.1:{peer_ports[u['id']]}"
    return fleet


def parse_key(hexkey):
    if hexkey is None:
        return None
    try:
        key = bytes.fromhex(hexkey.strip())
    except ValueError:
        key = b""
    if len(key) != 32:
        raise BadInput("fleet.signing_key_hex: must be 64 hex digits")
    return key


# ---------------------------------------------------------------------------------------------
# Comparison (pure)


def percentile(xs, q):
    """Linear-interpolated percentile of a non-empty list, q in [0, 100]."""
    s = sorted(xs)
    if len(s) == 1:
        return s[0]
    pos = (len(s) - 1) * q / 100.0
    lo = int(math.floor(pos))
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


def stats(xs):
    if not xs:
        return None
    return {"p50": percentile(xs, 50), "p95": percentile(xs, 95), "max": max(xs), "n": len(xs)}


def setpoint_diff(r, p):
    """Difference replayed - recorded of two setpoints of one kind: (norm, per axis) in m/s^2
    (accelerations) or m/s (the zero-velocity holds)."""
    a, b = (r.acc_ned, p.acc_ned) if r.mask == ACCEL_ONLY else (r.vel_ned, p.vel_ned)
    d = [y - x for x, y in zip(a, b)]
    return math.sqrt(sum(x * x for x in d)), d


def input_spans(setpoints, period_s, max_gap_s):
    """Sorted setpoints with the span of daemon time each one's inputs may come from: from the
    previous setpoint (a tick that runs late, e.g. a daemon that was not scheduled for a while,
    computes on whatever it has taken in by then) to its own time; at most max_gap_s long."""
    out = sorted(setpoints, key=lambda s: s.tau_s)
    prev = [s.tau_s - period_s for s in out[:1]] + [s.tau_s for s in out[:-1]]
    return out, [max(a, s.tau_s - max_gap_s) for a, s in zip(prev, out)]


def compare(recorded, replayed, window, period_s, tol_p95, tol_max, min_coverage, max_gap_s=0.5,
            late_inputs=(), max_excluded=0.25):
    """Compares the replayed setpoints in window = (start, end) (daemon clock, s) with the recorded
    ones. Each setpoint stands for the span from the previous one to itself (one control period,
    longer after a stall); a replayed setpoint is paired with the recorded ones whose spans overlap
    its own, widened by half a period either side for time-stamp jitter -- on the tick grid the
    tick before, the same tick and the tick after (within 1.5 control periods) -- and its
    difference is the smallest over those (`diff_norm_mps2`, the pass metric: what neither a
    one-tick shift nor a late tick explains); for reference, also the difference to the nearest
    one in time (`nearest_diff_norm_mps2`).

    late_inputs: (recorded, replayed) daemon times of the input frames the replayed daemon took
    in. A replayed setpoint computed while one of them was more than half a period late is left
    out (counted in `late_input_excluded`); more than max_excluded of them fails the replay as too
    poorly timed to judge."""
    start, end = window
    slack = 0.5 * period_s
    # When some input was more than half a period late: the union of [recorded, replayed) times.
    late = []
    for a, b in sorted((a, b) for a, b in late_inputs if b - a > slack):
        if late and a <= late[-1][1]:
            late[-1][1] = max(late[-1][1], b)
        else:
            late.append([a, b])
    late_t = [a for a, _ in late]
    ref = sorted((s for s in recorded if start <= s.tau_s <= end), key=lambda s: s.tau_s)
    cand, cand_from = input_spans(recorded, period_s, max_gap_s)
    cand_t = [s.tau_s for s in cand]
    rep_all, rep_from = input_spans(replayed, period_s, max_gap_s)
    rep = [(s, a) for s, a in zip(rep_all, rep_from) if start <= s.tau_s <= end]
    ref_t = [s.tau_s for s in ref]
    rep_t = [s.tau_s for s, _ in rep]
    tick, nearest, axes, dts = [], [], ([], [], []), []
    kind_mismatch, unmatched = 0, 0
    stalls = sum(1 for s, a in rep if s.tau_s - a > 1.5 * period_s)
    worst = None
    excluded = 0
    for p, p_from in rep:
        # An input still on its way when the replayed daemon computed this one: it computed on a
        # mix of old and current inputs that the recording never had (the goal and neighbours
        # are carried on with their velocity, the own position is not). Not judged.
        i = bisect.bisect_right(late_t, p.tau_s) - 1
        if i >= 0 and p.tau_s < late[i][1]:
            excluded += 1
            continue
        # Recorded spans [cand_from, tau] overlapping [p_from - slack, p.tau + slack]; both ends
        # are sorted, so the overlap is one slice.
        lo = bisect.bisect_left(cand_t, p_from - slack)
        hi = bisect.bisect_right(cand_from, p.tau_s + slack)
        cands = [r for r in cand[lo:hi] if r.mask == p.mask]
        if not cands:
            if hi > lo:
                kind_mismatch += 1
            else:
                unmatched += 1
            continue
        near = min(cands, key=lambda r: abs(r.tau_s - p.tau_s))
        dts.append(abs(near.tau_s - p.tau_s))
        nearest.append(setpoint_diff(near, p)[0])
        (n, d), r = min(((setpoint_diff(r, p), r) for r in cands), key=lambda x: x[0][0])
        tick.append(n)
        for k in range(3):
            axes[k].append(abs(d[k]))
        if worst is None or n > worst["diff_mps2"]:
            worst = {"t_s": p.tau_s, "diff_mps2": n, "recorded_t_s": r.tau_s,
                     "recorded_ned": list(r.acc_ned), "replayed_ned": list(p.acc_ned)}
    # Coverage: the recorded setpoints that have a replayed one within a control period.
    covered = sum(1 for t in ref_t
                  if (i := bisect.bisect_left(rep_t, t - period_s)) < len(rep_t) and rep_t[i] <= t + period_s)
    coverage = covered / len(ref) if ref else 0.0
    failures = []
    if coverage < min_coverage:
        failures.append(f"only {covered} of {len(ref)} recorded setpoints have a replayed one within "
                        f"a control period ({coverage:.1%} < {min_coverage:.0%})")
    if excluded > max_excluded * max(len(rep), 1):
        failures.append(f"{excluded} of {len(rep)} replayed setpoints were computed while an input "
                        "was late: the replay's timing was too poor to judge")
    if kind_mismatch > 0.01 * max(len(rep), 1):
        failures.append(f"{kind_mismatch} replayed setpoints of another kind than the recorded ones "
                        "(acceleration vs zero-velocity hold)")
    s = stats(tick)
    if s is None:
        failures.append("no setpoint compared")
    else:
        if s["p95"] > tol_p95:
            failures.append(f"p95 of the difference {s['p95']:.4f} m/s^2 > {tol_p95} m/s^2")
        if s["max"] > tol_max:
            failures.append(f"max of the difference {s['max']:.4f} m/s^2 > {tol_max} m/s^2 "
                            f"(at t = {worst['t_s']:.2f} s)")
    return {
        "recorded_in_window": len(ref),
        "replayed_in_window": len(rep),
        "compared": len(tick),
        "covered": covered,
        "coverage": coverage,
        "unmatched_replayed": unmatched,
        "kind_mismatch": kind_mismatch,
        "replay_stalls": stalls,
        "late_input_excluded": excluded,
        "identical_fraction": sum(1 for x in nearest if x <= 1e-3) / len(nearest) if nearest else 0.0,
        "diff_norm_mps2": s,
        "diff_abs_mps2": {ax: stats(v) for ax, v in zip(("north", "east", "down"), axes)},
        "nearest_diff_norm_mps2": stats(nearest),
        "nearest_time_offset_s": stats(dts),
        "worst": worst,
        "tolerance": {"p95_mps2": tol_p95, "max_mps2": tol_max, "min_coverage": min_coverage},
        "failures": failures,
        "passed": not failures,
    }


def travel(states, window):
    """Path length, displacement and height change of the daemon's own states (fleet NED)."""
    pts = [(m.x, m.y, m.z) for t, m in states if window[0] <= t <= window[1]]
    if len(pts) < 2:
        return {"path_m": 0.0, "displacement_m": 0.0, "climb_m": 0.0, "states": len(pts)}
    path = sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))
    zs = [-p[2] for p in pts]
    return {"path_m": path, "displacement_m": math.dist(pts[0], pts[-1]),
            "height_range_m": [min(zs), max(zs)], "states": len(pts)}


# ---------------------------------------------------------------------------------------------
# The replay


class Signer:
    """Re-encodes frames as their sender, signed with fresh timestamps (one stream per sender)."""

    def __init__(self, key):
        self.key = key
        self.codecs = {}
        self.decoder = new_codec()

    def encode(self, frame):
        if self.key is None:
            return frame.raw
        mav = self.codecs.get(frame.src)
        if mav is None:
            mav = new_codec(*frame.src)
            mav.signing.secret_key = self.key
            mav.signing.link_id = 0
            mav.signing.sign_outgoing = True
            self.codecs[frame.src] = mav
        now = int((time.time() - SIGNING_EPOCH_S) * 1e5)
        mav.signing.timestamp = max(mav.signing.timestamp, now)
        mav.seq = frame.msg.get_seq()
        return frame.msg.pack(mav)


@dataclass
class ReplayResult:
    setpoints: list = field(default_factory=list)        # Setpoint (daemon clock)
    setpoint_wall: list = field(default_factory=list)    # (wall s, daemon clock s)
    states: list = field(default_factory=list)           # (daemon clock s, msg), after the run
    state_wall: list = field(default_factory=list)       # (wall s, msg) as received
    commands: list = field(default_factory=list)         # dicts
    lateness_s: list = field(default_factory=list)       # send lateness, wall s
    frames_sent: int = 0
    undecodable: int = 0
    exit_code: object = None
    anchor_wall: float = 0.0
    anchor_first: object = None  # the anchor taken from the daemon's first frame
    died: str = ""


def find_aviary(arg):
    if arg:
        p = Path(arg)
    elif os.environ.get("AVIARY_BIN"):
        p = Path(os.environ["AVIARY_BIN"])
    else:
        p = REPO_ROOT / "target" / "debug" / "aviary"
    if not p.is_file():
        raise BadInput(f"aviary binary not found at {p} (build with `cargo build --workspace`, "
                       "or pass --aviary-bin / set AVIARY_BIN)")
    return p


def run_replay(rec, fleet, args, work):
    """Starts the daemon on a replay fleet file and plays the recording to it."""
    k = args.time_scale or rec.time_scale
    key = parse_key(fleet["fleet"].get("signing_key_hex"))
    swarm_signer = Signer(key)
    ap_signer = Signer(key if fleet["fleet"].get("sign_autopilot_links") else None)

    ap = udp_socket()
    coord = udp_socket()
    peers = {u["id"]: udp_socket() for u in fleet["uav"] if u["id"] != rec.uav}
    # The daemon binds port 0 for its swarm socket (no race for a free port with other
    # processes); its first swarm frame (a heartbeat at start-up) tells where it is.
    daemon_swarm = None
    coord_id = fleet["swarm"].get("coordinator_system_id", 250)
    replay_path = work / "replay-fleet.toml"
    replay_path.write_text(toml_dump(replay_fleet(
        fleet, rec.uav, ap.getsockname()[1], 0,
        {i: s.getsockname()[1] for i, s in peers.items()}, coord.getsockname()[1])))

    def swarm_socket_of(src):
        return peers.get(src[0], coord) if src[0] != coord_id else coord

    # The blind schedule: (daemon clock s, order, socket, encoder, frame). ACKs are answered live.
    schedule = [(f.tau_s, i, ap, ap_signer, f) for i, f in enumerate(rec.autopilot) if f.type != "COMMAND_ACK"]
    schedule += [(f.tau_s, len(rec.frames) + i, swarm_socket_of(f.src), swarm_signer, f)
                 for i, f in enumerate(rec.swarm)]
    schedule.sort(key=lambda e: (e[0], e[1]))
    first_daemon_tau = rec.daemon[0].tau_s
    answers = {kk: list(v) for kk, v in rec.answers.items()}

    log = open(work / f"uav-{rec.uav}.log", "w")
    cmd = [str(args.aviary_bin), "uav", "--config", str(replay_path), "--id", str(rec.uav),
           "--time-scale", repr(k), "--tlog", str(work / f"uav-{rec.uav}.tlog")]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log,
                            env={**os.environ, "RUST_LOG": os.environ.get("RUST_LOG", "info")})
    res = ReplayResult()
    parsers = {}
    daemon_ap_addr = None
    pending = []  # heap of (wall due, order, socket, encoder, frame) for live answers
    order = 0
    idx = 0
    socks = [ap, coord, *peers.values()]
    start_deadline = time.monotonic() + args.start_timeout_s
    end_wall = None
    stop_sent = False

    def handle(sock, data, addr, now):
        nonlocal daemon_ap_addr, daemon_swarm, order
        p = parsers.setdefault(sock.fileno(), new_codec())
        try:
            msgs = p.parse_buffer(bytearray(data)) or []
        except Exception:  # noqa: BLE001
            res.undecodable += 1
            return
        for m in msgs:
            if m.get_type() == "BAD_DATA" or (m.get_srcSystem(), m.get_srcComponent()) != (rec.uav, COMP_ONBOARD):
                continue
            t = m.get_type()
            if sock is ap:
                daemon_ap_addr = addr
                if t == "SET_POSITION_TARGET_LOCAL_NED":
                    res.setpoints.append(setpoint_of(m))
                    res.setpoint_wall.append((now, m.time_boot_ms / 1000.0))
                    # The setpoints carry the daemon's clock: re-anchor the schedule on the
                    # earliest arrival (lower envelope), as the recording's clock was measured.
                    est = now - m.time_boot_ms / 1000.0 / k
                    if res.anchor_first is None:
                        res.anchor_first = res.anchor_wall
                        res.anchor_wall = est
                    else:
                        res.anchor_wall = min(res.anchor_wall, est)
                elif t in ("COMMAND_LONG", "COMMAND_INT"):
                    kk = command_key(m)
                    queue = answers.get(kk)
                    recorded = queue.pop(0) if queue else None
                    res.commands.append({"command": m.command, "params": list(kk[2]),
                                         "recorded": recorded is not None,
                                         "answers": len(recorded) if recorded else 0})
                    for delay, f in recorded or []:
                        order += 1
                        heapq.heappush(pending, (now + delay / k, order, ap, ap_signer, f))
            else:
                daemon_swarm = daemon_swarm or addr
                if t == "LOCAL_POSITION_NED" and sock is coord:
                    # The daemon sends each state to every peer: keep the coordinator's copy. Its
                    # time_boot_ms is the mission clock: timed by arrival instead.
                    res.state_wall.append((now, m))

    # No collector pauses while frames are due every few ms (the recording is already in memory).
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        while True:
            now = time.monotonic()
            if (daemon_ap_addr is None or daemon_swarm is None) and now > start_deadline:
                raise BadInput(f"the daemon sent nothing on its autopilot or swarm link within "
                               f"{args.start_timeout_s} s (see {work / f'uav-{rec.uav}.log'})")
            # Send what is due, once both of the daemon's sockets are known.
            if daemon_ap_addr is not None and daemon_swarm is not None:
                while idx < len(schedule):
                    due = res.anchor_wall + schedule[idx][0] / k
                    if due > now:
                        break
                    _, _, sock, enc, f = schedule[idx]
                    to = daemon_ap_addr if sock is ap else daemon_swarm
                    try:
                        sock.sendto(enc.encode(f), to)
                    except OSError:
                        pass  # the daemon's socket is not up (yet, or any more): UDP is lossy
                    res.lateness_s.append(now - due)
                    res.frames_sent += 1
                    idx += 1
                while pending and pending[0][0] <= now:
                    _, _, sock, enc, f = heapq.heappop(pending)
                    sock.sendto(enc.encode(f), daemon_ap_addr)
                    res.frames_sent += 1
            if idx >= len(schedule) and not pending and daemon_swarm is not None and not stop_sent:
                proc.send_signal(signal.SIGTERM)
                stop_sent = True
                end_wall = now + args.stop_timeout_s
            code = proc.poll()
            if code is not None:
                res.exit_code = code
                if not stop_sent:
                    res.died = f"the daemon exited with {code} during the replay"
                break
            if end_wall is not None and now > end_wall:
                proc.kill()
                res.exit_code = proc.wait()
                res.died = "the daemon did not stop on SIGTERM"
                break
            # Wait for input or the next due frame.
            nxt = [0.05]
            if daemon_ap_addr is not None and daemon_swarm is not None and idx < len(schedule):
                nxt.append(res.anchor_wall + schedule[idx][0] / k - now)
            if pending:
                nxt.append(pending[0][0] - now)
            ready, _, _ = select.select(socks, [], [], max(0.0, min(nxt)))
            for s in ready:
                while True:
                    try:
                        data, addr = s.recvfrom(65536)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    # Stamped after it was read: never earlier than its arrival (the clock
                    # anchor is a lower envelope, so late stamps are harmless, early ones not).
                    now = time.monotonic()
                    first = daemon_ap_addr is None and s is ap
                    handle(s, data, addr, now)
                    if first and daemon_ap_addr is not None:
                        # The daemon's clock started just before its first frame: anchor here.
                        res.anchor_wall = now - first_daemon_tau / k
    finally:
        gc.enable()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if res.exit_code is None:
            res.exit_code = proc.returncode
        log.close()
        for s in socks:
            s.close()
    res.time_scale = k
    res.states = [((w - res.anchor_wall) * k, m) for w, m in res.state_wall]
    res.tlog = work / f"uav-{rec.uav}.tlog"
    return res


def unique_states(rec):
    """The recorded daemon's own states (logged once per swarm peer): one per send, as
    (daemon clock s when sent, LOCAL_POSITION_NED in fleet NED). A state's own time_boot_ms is
    the mission clock (0 before the barrier starts, frozen while holding), not the daemon's, so
    the send is timed by the recording."""
    seen, out = set(), []
    for f in rec.states:
        m = f.msg
        key = (m.time_boot_ms, m.x, m.y, m.z, m.vx, m.vy, m.vz)
        if key not in seen:
            seen.add(key)
            out.append((f.tau_s, m))
    return out


def windows(rec, states, takeoff_alt_m, end_margin_s):
    """(take-off, formation flight) windows on the daemon clock. Take-off: from the engagement
    (the first autopilot HEARTBEAT armed in OFFBOARD / GUIDED) until the UAV's own state first
    reaches 80 % of the take-off height above where it was then. Formation flight: from there to
    end_margin_s before the last recorded acceleration setpoint (the shutdown)."""
    if rec.engaged_s is None or rec.last_accel_s is None:
        raise BadInput("the recording never shows the vehicle engaged (armed in OFFBOARD/GUIDED) "
                       "with acceleration setpoints")
    before = [m for t, m in states if t <= rec.engaged_s] or [m for _, m in states[:1]]
    if not before:
        raise BadInput("the recording holds no state of the daemon's own UAV")
    home_up = -before[-1].z
    climbed = next((t for t, m in states if t >= rec.engaged_s and -m.z - home_up >= 0.8 * takeoff_alt_m), None)
    if climbed is None:
        raise BadInput(f"the UAV never climbed to 80 % of its take-off height ({takeoff_alt_m} m)")
    end = rec.last_accel_s - end_margin_s
    if end <= climbed:
        raise BadInput("the recording ends before the formation flight starts")
    return (rec.engaged_s, climbed), (climbed, end)


def frame_key(f):
    """Sender, message id and payload: the same after re-encoding or re-signing."""
    raw = f.raw
    if raw[0] == 0xFD:
        return (f.src, bytes(raw[7:10]), bytes(raw[10:10 + raw[1]]).rstrip(b"\0"))
    return (f.src, bytes(raw[5:6]), bytes(raw[6:6 + raw[1]]).rstrip(b"\0"))


def input_arrivals(rec, replay_tlog):
    """Every input frame the replayed daemon took in: (link, recorded daemon time, replayed daemon
    time), from both daemons' tlogs (each stamps a frame when the daemon handles it). None when
    the replay's tlog cannot be read."""
    try:
        rep = Recording(replay_tlog, rec.uav)
    except BadInput:
        return None
    got = {}
    for f in rep.frames:
        if f.src != (rec.uav, COMP_ONBOARD):
            got.setdefault(frame_key(f), []).append(f.tau_s)
    out = []
    for f in rec.autopilot + rec.swarm:
        taus = got.get(frame_key(f))
        if taus:
            out.append(("autopilot" if f.src[0] == rec.uav else "swarm", f.tau_s, taus.pop(0)))
    return out


def build_report(rec, res, args, takeoff, window):
    k = res.time_scale
    period = 1.0 / args.control_hz
    arrivals = input_arrivals(rec, res.tlog)
    late = [(a, b) for _, a, b in arrivals or []]
    cmp = compare(rec.setpoints, res.setpoints, window, period, args.tol_p95, args.tol_max,
                  args.min_coverage, late_inputs=late)
    if res.died:
        cmp["failures"].insert(0, res.died)
        cmp["passed"] = False
    climb = compare(rec.setpoints, res.setpoints, takeoff, period, math.inf, math.inf, 0.0,
                    late_inputs=late)
    replay_clock = None
    if len(res.setpoint_wall) >= 10:
        k_fit, w0, rms = clock_fit(res.setpoint_wall)
        replay_clock = {"time_scale": k_fit, "fit_rms_s": rms,
                        # How far the first-frame anchor was from the daemon's clock, and the
                        # final anchor (daemon s; > 0: the clock started later than assumed).
                        "first_frame_anchor_error_s": (w0 - res.anchor_first) * k if res.anchor_first else None,
                        "anchor_error_s": (w0 - res.anchor_wall) * k}
    late = [x * k for x in res.lateness_s]
    commands = res.commands
    return {
        "tool": "flight_replayer",
        "uav": rec.uav,
        "recording": str(args.dir),
        "recorded_time_scale": rec.time_scale,
        "replay_time_scale": k,
        "window_s": list(window),
        "window_note": "formation flight on the daemon clock (scaled s since the daemon started): "
                       "from the UAV reaching 80 % of its take-off height after the engagement (the "
                       "first autopilot HEARTBEAT armed in OFFBOARD/GUIDED) to end_margin_s before "
                       "the last recorded acceleration setpoint",
        "takeoff_window_s": list(takeoff),
        "recorded_setpoints": len(rec.setpoints),
        "replayed_setpoints": len(res.setpoints),
        "comparison": cmp,
        "takeoff_comparison": {key: climb[key] for key in ("compared", "coverage", "diff_norm_mps2",
                                                          "nearest_diff_norm_mps2", "worst")},
        "vehicle_recorded": travel(unique_states(rec), window),
        "vehicle_replayed": travel(res.states, window),
        "commands": {
            "sent": len(commands),
            "answered_as_recorded": sum(1 for c in commands if c["recorded"] and c["answers"]),
            "unanswered_as_recorded": sum(1 for c in commands if c["recorded"] and not c["answers"]),
            "not_in_recording": [c for c in commands if not c["recorded"]],
        },
        "replay_timing": {
            "frames_sent": res.frames_sent,
            "send_late_s": stats(late),
            "daemon_clock": replay_clock,
            "input_delay_s": None if arrivals is None else
            {link: stats([b - a for l, a, b in arrivals if l == link]) for link in ("autopilot", "swarm")},
        },
        "undecodable_frames": {"recording": rec.undecodable, "replay": res.undecodable},
        "daemon_exit_code": res.exit_code,
        "passed": cmp["passed"],
    }


def load_fleet(path, uav_id):
    """A fleet file as plain TOML data, checked just enough to be rewritten for the replay (the
    daemon validates the rest and names what is wrong)."""
    if not path.is_file():
        raise BadInput(f"{path}: no such file")
    try:
        fleet = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise BadInput(f"{path}: not TOML: {e}") from e
    try:
        ids = [u["id"] for u in fleet["uav"]]
        fleet["swarm"]["coordinator_addr"]
        fleet["barrier"]["center"][2]
        fleet["fleet"]
    except (KeyError, TypeError, IndexError) as e:
        raise BadInput(f"{path}: not a fleet file (missing {e})") from e
    if uav_id not in ids:
        raise BadInput(f"{path}: no [[uav]] with id {uav_id}")
    return fleet


def parse_tolerance(s):
    parts = s.split(",")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r}: expected P95 or P95,MAX in m/s^2") from None
    if len(vals) not in (1, 2) or not all(v > 0 and math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"{s!r}: expected P95 or P95,MAX, both > 0")
    return (vals[0], vals[1] if len(vals) == 2 else max(DEFAULT_TOL_MAX, vals[0]))


def main(argv=None):
    ap = argparse.ArgumentParser(prog="flight_replayer.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", type=Path, help="output folder of `aviary sitl` (tlogs/uav-N.tlog, fleet.toml)")
    ap.add_argument("--uav", type=int, required=True, metavar="N", help="the UAV to replay (its fleet id)")
    ap.add_argument("--aviary-bin", type=Path, metavar="PATH", help="the aviary binary (default $AVIARY_BIN, else target/debug/aviary)")
    ap.add_argument("--time-scale", type=float, metavar="K",
                    help="the replay daemon's time scale (default: the recording's, measured from its setpoints)")
    ap.add_argument("--tolerance", type=parse_tolerance, metavar="P95[,MAX]",
                    default=(DEFAULT_TOL_P95, DEFAULT_TOL_MAX),
                    help="pass when the p95 and the max of the setpoint difference (norm of the "
                         f"acceleration difference, m/s^2) are within these (default {DEFAULT_TOL_P95},{DEFAULT_TOL_MAX})")
    ap.add_argument("--min-coverage", type=float, metavar="F", default=DEFAULT_MIN_COVERAGE,
                    help=f"fraction of recorded setpoints that need a replayed partner (default {DEFAULT_MIN_COVERAGE})")
    ap.add_argument("--min-setpoints", type=int, metavar="N", default=DEFAULT_MIN_SETPOINTS,
                    help=f"a recording with fewer setpoints in the window is bad input (default {DEFAULT_MIN_SETPOINTS})")
    ap.add_argument("--end-margin-s", type=float, metavar="S", default=DEFAULT_END_MARGIN_S,
                    help=f"daemon seconds left out before the recording's shutdown (default {DEFAULT_END_MARGIN_S})")
    ap.add_argument("--fleet", type=Path, metavar="FLEET.toml",
                    help="give the daemon this fleet file instead of DIR/fleet.toml (its links are "
                         "rewritten the same way), e.g. to check a change of gains against a recording")
    ap.add_argument("--work", type=Path, metavar="DIR", help="folder for the replay fleet file, the daemon's log and "
                    "its .tlog (default DIR/replay/uav-N)")
    ap.add_argument("--out", type=Path, metavar="REPORT.json", help="write the report here")
    ap.add_argument("--start-timeout-s", type=float, default=20.0, help=argparse.SUPPRESS)
    ap.add_argument("--stop-timeout-s", type=float, default=15.0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    args.tol_p95, args.tol_max = args.tolerance
    try:
        if args.time_scale is not None and not (0 < args.time_scale <= 1000):
            raise BadInput("--time-scale must be in (0, 1000]")
        if not 0 < args.min_coverage <= 1:
            raise BadInput("--min-coverage must be in (0, 1]")
        args.aviary_bin = find_aviary(args.aviary_bin)
        rec_fleet = load_fleet(args.dir / "fleet.toml", args.uav)
        fleet = load_fleet(args.fleet, args.uav) if args.fleet else rec_fleet
        tlog = args.dir / "tlogs" / f"uav-{args.uav}.tlog"
        if not tlog.is_file():
            raise BadInput(f"{tlog}: no such file")
        args.control_hz = float(rec_fleet.get("rates", {}).get("control_hz", 50.0))
        rec = Recording(tlog, args.uav)
        uav = next(u for u in rec_fleet["uav"] if u["id"] == args.uav)
        takeoff_alt = uav.get("takeoff_alt_m") or max(rec_fleet["barrier"]["center"][2], 1.0)
        takeoff, window = windows(rec, unique_states(rec), takeoff_alt, args.end_margin_s)
        in_window = sum(1 for s in rec.setpoints if window[0] <= s.tau_s <= window[1] and s.mask == ACCEL_ONLY)
        if in_window < args.min_setpoints:
            raise BadInput(f"the recording's formation flight holds {in_window} acceleration setpoints "
                           f"(< --min-setpoints {args.min_setpoints}): too short to compare")
        work = args.work or args.dir / "replay" / f"uav-{args.uav}"
        work.mkdir(parents=True, exist_ok=True)
        res = run_replay(rec, fleet, args, work)
        if res.exit_code == 2 and not res.setpoints:
            raise BadInput(f"the daemon rejected the replay (exit 2; see {work / f'uav-{args.uav}.log'})")
        report = build_report(rec, res, args, takeoff, window)
    except BadInput as e:
        print(f"flight_replayer: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    text = json.dumps(report, indent=2)
    if args.out:
        args.out.write_text(text + "\n")
    c = report["comparison"]
    d = c["diff_norm_mps2"] or {"p50": float("nan"), "p95": float("nan"), "max": float("nan")}
    verdict = "MATCH" if report["passed"] else "MISMATCH"
    print(f"uav {args.uav} replay x{report['replay_time_scale']:.3g} (recorded x{report['recorded_time_scale']:.3g}): "
          f"{verdict}: {c['compared']} replayed vs {c['recorded_in_window']} recorded setpoints over {report['window_s'][0]:.1f}-"
          f"{report['window_s'][1]:.1f} s, |diff| p50 {d['p50']:.4f} p95 {d['p95']:.4f} max {d['max']:.4f} m/s^2 "
          f"(tolerance p95 {args.tol_p95}, max {args.tol_max})")
    for f in c["failures"]:
        print(f"  {f}")
    return EXIT_PASS if report["passed"] else EXIT_MISMATCH


if __name__ == "__main__":
    sys.exit(main())
