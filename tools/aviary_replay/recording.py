"""Reading a recorded daemon's .tlog: the frames split by sender (its autopilot, the daemon itself,
the swarm) and put on the recorded daemon's clock, the recorded answers to its commands, the
comparison windows, and when the replayed daemon took in the same inputs.
"""
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from . import BadInput
from .compare import ACCEL_ONLY, Setpoint

os.environ.setdefault("MAVLINK20", "1")
try:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402
except ImportError:
    sys.exit("flight_replayer: needs pymavlink: pip install pymavlink "
             "(or use .venv/bin/python after bash scripts/test.sh)")

COMP_ONBOARD = 191
ARMED_FLAG = 128
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
PX4_MAIN_OFFBOARD = 6
COPTER_GUIDED = 4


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


def is_goal_for_another(msg, uav_id):
    """A swarm goal (SET_POSITION_TARGET_LOCAL_NED) addressed to another UAV."""
    return msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and msg.target_system != uav_id


def host_tlogs(tlogs_dir, uav_id):
    """The host recordings of the swarm group that daemon `uav_id` heard through its host's tap
    (`uav-host-A-B[-IP].tlog`, A <= uav_id <= B): `aviary uav` hosting several daemons on a
    multicast or broadcast fleet records the group once for all of them, not in each daemon's
    own .tlog. Such a recording is what the host's tap accepted, stamped when the tap read it:
    a daemon that fell behind its tap lost some of it (counted as overruns in its log), and it
    took the rest in a little later."""
    found = []
    for p in sorted(Path(tlogs_dir).glob("uav-host-*.tlog")):
        parts = p.stem.split("-")
        try:
            lo, hi = int(parts[2]), int(parts[3])
        except (IndexError, ValueError):
            continue
        if lo <= uav_id <= hi:
            found.append(p)
    return found


class Recording:
    """One daemon's tlog, split by sender and put on the recorded daemon's clock; with
    `group_tlogs` (see `host_tlogs`), what others sent on the group, heard by its host."""

    def __init__(self, tlog_path, uav_id, group_tlogs=()):
        self.uav = uav_id
        self.undecodable = 0
        self.frames = []
        codec = new_codec()
        sources = [(tlog_path, True)] + [(p, False) for p in group_tlogs]
        for path, own in sources:
            try:
                records = read_tlog(path)
            except OSError as e:
                raise BadInput(f"{path}: cannot read: {e.strerror}") from e
            for t_us, raw in records:
                try:
                    msg = codec.decode(bytearray(raw))
                except Exception:  # noqa: BLE001 - pymavlink raises MAVError and struct errors
                    self.undecodable += 1
                    continue
                src = (msg.get_srcSystem(), msg.get_srcComponent())
                if not own and (src[0] == uav_id or is_goal_for_another(msg, uav_id)):
                    # The host heard this daemon's own frames too (the group loops them back):
                    # its own .tlog is their record. Goals for the other UAVs its endpoint
                    # skipped (counted, not recorded) before they reached the daemon.
                    continue
                self.frames.append(Frame(t_us / 1e6, src, msg, raw))
        # In time order across the files (each is in order on its own).
        self.frames.sort(key=lambda f: f.t_wall_s)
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
    time), from both daemons' tlogs (each stamps a frame when the daemon handles it; a hosted
    recording's group frames when its host's tap read them, see `host_tlogs`). None when the
    replay's tlog cannot be read."""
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
