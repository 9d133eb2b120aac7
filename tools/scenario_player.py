#!/usr/bin/env python3
"""Play a timed scenario script against a running Aviary stack, over MAVLink (pymavlink).

    scenario_player.py SCRIPT.toml --fleet DIR/fleet.toml [--time-scale K] [--log OUT.csv]

The stack is anything flying the fleet file: `aviary sitl SCENARIO --out DIR --time-scale K` (which
writes DIR/fleet.toml before it starts the coordinator and the daemons), or daemons next to real
autopilots. The player is one more MAVLink participant, like a ground station:

- to every daemon (each `[[uav]] swarm_addr`) it sends dynamic obstacles (OBSTACLE_DISTANCE_3D),
  to one daemon an operator's goal override (SET_POSITION_TARGET_LOCAL_NED, the coordinator's goal
  encoding: target (uav, 191), fleet NED, type_mask 0x0DC0), both as system
  `[swarm] operator_system_id` (default 255), component 190, MAVLink 2, signed with
  `[fleet] signing_key_hex` (link id 0) when the fleet has a key;
- to each autopilot (the UDP address in its `[[uav]] link`, `udpout:HOST:PORT` as `aviary sitl`
  writes it, or --link ID=HOST:PORT) it talks as a GCS: HEARTBEATs, NAV_LAND, PARAM_SET, and it
  listens to the telemetry, which gives it the vehicles' simulated clock and altitude.

Times: script times are simulated seconds (the stack's clock runs --time-scale times faster than
the wall clock) from the script clock's start, see `clock`. The vehicles' clock is the
time_boot_ms of their telemetry: for sitl_mock that is its simulated time, the `t` of
DIR/truth.csv and DIR/trajectory.csv, so the log lines up with the flown trajectory.

Script file (TOML, strict: an unknown key or a bad value is an error naming the file and the key,
exit code 2). Positions are fleet ENU metres (x east, y north, z up), velocities m/s:

    clock = "airborne"     # when the script clock starts (t = 0), optional:
                           #   "airborne" (default): once every UAV's altitude above its home
                           #              (GLOBAL_POSITION_INT.relative_alt) exceeds airborne_alt_m
                           #   "start":   once every UAV has been heard (right after launch;
                           #              the player first checks for 1 s that the vehicles'
                           #              clock runs at --time-scale)
                           #   "sim":     the vehicles' own simulated clock (t = truth.csv's t)
    airborne_alt_m = 1.0   # optional, m (> 0)

    [[action]]             # at least one; any order; numbered #1, #2, ... in file order
    type = "obstacle"      # a dynamic obstacle (sphere) appears and moves
    at_s = 5.0             # required, s (>= 0): first report
    until_s = 60.0         # required, s (> at_s): last report; the daemons drop the obstacle
                           #   timeouts.goal_hold_after_s (5 s) after it, carrying it on with
                           #   its velocity meanwhile
    id = 1                 # required, 0..65534: obstacle id (OBSTACLE_DISTANCE_3D.obstacle_id)
    center = [40.0, 0.0, 5.0]    # required: the centre at at_s
    velocity = [-1.0, 0.0, 0.0]  # optional ([0, 0, 0]): centre(t) = center + velocity * (t - at_s)
    radius = 1.0           # required, m (> 0)
    rate_hz = 10.0         # optional (10), Hz of simulated time, 0.5..10: the daemons estimate
                           #   an obstacle's velocity from successive reports 0.05..2 s apart
                           #   (a report is sent at the first at_s + k / rate_hz at least 3/4 of a
                           #   period after the last one, with the position for the moment sent)

    [[action]]
    type = "take_out"      # a UAV taken out: MAV_CMD_NAV_LAND to its autopilot, as a GCS would
    at_s = 20.0
    uav = 3                # required: a [[uav]] id of the fleet file

    [[action]]
    type = "goal_override" # the operator overrides one UAV's formation goal for a while
    at_s = 30.0
    until_s = 40.0         # required (> at_s): last goal sent
    uav = 2
    position = [30.0, 2.0, 5.0]  # required: the goal at at_s
    velocity = [1.0, 0.0, 0.0]   # optional ([0, 0, 0]): goal(t) = position + velocity * (t - at_s)
    rate_hz = 10.0         # optional (10), 0.5..50, and faster than one per timeouts.goal_stale_s:
                           #   the daemon follows an override only while it is fresher than that

    [[action]]
    type = "link_cut"      # one UAV's autopilot link cut for a while (sitl_mock only: it sets
    at_s = 35.0            #   the mock's SIM_LINK_CUT_S parameter; the PARAM_VALUE echo confirms)
    uav = 1
    duration_s = 3.0       # required, s, (0, 3600]

Two obstacle actions may share an id (the same obstacle again later) when their windows
[at_s, until_s] do not overlap; two link cuts of one UAV may not overlap either.

Every action is confirmed where MAVLink allows: take_out waits for the COMMAND_ACK (ACCEPTED),
link_cut for the PARAM_VALUE echo and then for the telemetry to stop and come back. Obstacles and
goals are fire-and-forget UDP (their time_boot_ms is the simulated time of the position sent);
the player warns when a daemon's port refuses them. It exits once every action is done: a stream
after until_s, a take-out acknowledged, a link cut once the telemetry is back. An action whose time
has passed when the clock starts (e.g. clock = "sim" late in a flight) starts at once.

--log OUT.csv gets one row per event, header
`script_t,sim_t,wall_t,event,action,uav,obstacle_id,x,y,z,vx,vy,vz,radius,detail`:
script_t on the script clock, sim_t on the vehicles' simulated clock (truth.csv's t), wall_t wall
seconds since the player started; action the action's number; x..vz fleet ENU (an obstacle's
centre and velocity, a goal's position and velocity). Events: clock_start (detail: the clock),
obstacle (one report sent to every daemon), obstacle_end, take_out (sent), take_out_ack (detail:
the MAV_RESULT), goal (one override goal sent), goal_end, link_cut (sent), link_cut_ack,
link_restored (detail: how long the telemetry was silent, simulated s), error (detail: what failed).

Exit codes: 0 every action played and confirmed; 1 the stack could not be reached (no telemetry
within --timeout), was lost (no vehicle heard for --lost-after), or an action failed; 2 bad input
(script, fleet file or options; the message names the file and the key).
"""
import argparse
import csv
import difflib
import math
import os
import select
import socket
import sys
import time
import tomllib

os.environ.setdefault("MAVLINK20", "1")
try:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink
except ImportError:
    sys.exit("scenario_player: needs pymavlink: pip install pymavlink "
             "(or use .venv/bin/python after bash scripts/test.sh)")

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

COMP_GCS = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190: the player's component
COMP_AUTOPILOT = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1
COMP_ONBOARD = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191: the daemons
GOAL_TYPE_MASK = 0x0DC0  # position + velocity, as the coordinator's goals
LINK_CUT_PARAM = "SIM_LINK_CUT_S"
OBSTACLE_RATE_HZ = (0.5, 10.0)
GOAL_RATE_HZ = (0.5, 50.0)
LINK_CUT_MAX_S = 3600.0
ACK_RETRY_WALL_S = 0.5
ACK_TIMEOUT_WALL_S = 5.0
HELLO_PERIOD_WALL_S = 1.0
# The vehicles' clock rate is checked against --time-scale over this long before any action.
RATE_CHECK_WALL_S = 1.0
# Telemetry messages whose time_boot_ms is the vehicle's (simulated) clock.
CLOCK_MSGS = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE")

LOG_HEADER = ["script_t", "sim_t", "wall_t", "event", "action", "uav", "obstacle_id",
              "x", "y", "z", "vx", "vy", "vz", "radius", "detail"]


class BadInput(Exception):
    """Bad script, fleet file or option; the message names the file and the key. Exit 2."""


class PlayError(Exception):
    """The stack cannot be reached or was lost. Exit 1."""


# ---------------------------------------------------------------------------------------------
# Strict reading of TOML tables

REQUIRED = object()


class Table:
    """One TOML table read strictly: `only` rejects unknown keys, typed getters check values."""

    def __init__(self, path, where, data):
        self.path, self.where, self.data = path, where, data
        if not isinstance(data, dict):
            self.fail("", f"must be a table, got {data!r}")

    def fail(self, key, reason):
        name = f"{self.where}{key}" if key else self.where.rstrip(": ")
        raise BadInput(f"{self.path}: {name}: {reason}" if name else f"{self.path}: {reason}")

    def get(self, key, default=REQUIRED):
        if key in self.data:
            return self.data[key]
        if default is REQUIRED:
            self.fail(key, "missing (required)")
        return default

    def number(self, key, default=REQUIRED, lo=None, hi=None, lo_open=False):
        v = self.get(key, default)
        if not is_number(v):
            self.fail(key, f"must be a number, got {v!r}")
        v = float(v)
        if lo is not None and (v < lo or (lo_open and v == lo)):
            self.fail(key, f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and v > hi:
            self.fail(key, f"must be <= {hi:g}, got {v:g}")
        return v

    def integer(self, key, default=REQUIRED, lo=None, hi=None):
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(key, f"must be an integer, got {v!r}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            self.fail(key, f"must be in {lo}..{hi}, got {v}")
        return v

    def vec3(self, key, default=REQUIRED):
        v = self.get(key, default)
        if not (isinstance(v, list) and len(v) == 3 and all(is_number(x) for x in v)):
            self.fail(key, f"must be an array of 3 finite numbers [x, y, z], got {v!r}")
        return tuple(float(x) for x in v)

    def choice(self, key, choices, default=REQUIRED):
        v = self.get(key, default)
        if v not in choices:
            self.fail(key, f"must be one of {', '.join(repr(c) for c in choices)}, got {v!r}")
        return v

    def string(self, key, default=REQUIRED):
        v = self.get(key, default)
        if not isinstance(v, str):
            self.fail(key, f"must be a string, got {v!r}")
        return v

    def boolean(self, key, default=REQUIRED):
        v = self.get(key, default)
        if not isinstance(v, bool):
            self.fail(key, f"must be true or false, got {v!r}")
        return v

    def only(self, allowed):
        """Rejects keys outside `allowed` before any value is read (a typo is named as such)."""
        unknown = sorted(set(self.data) - set(allowed))
        if unknown:
            near = difflib.get_close_matches(unknown[0], allowed, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            self.fail(unknown[0], f"unknown key ({hint}allowed: {', '.join(sorted(allowed))})")


def is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def load_toml(path, what):
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise BadInput(f"{path}: no such {what}") from None
    except OSError as e:
        raise BadInput(f"{path}: cannot read the {what}: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise BadInput(f"{path}: not valid TOML: {e}") from None


def parse_host_port(text):
    """'HOST:PORT' or '[V6]:PORT' -> (host, port), or None."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        return None
    return host.strip("[]"), int(port)


# ---------------------------------------------------------------------------------------------
# The fleet file (only what the player needs; the stack validates the rest)

class FleetUav:
    def __init__(self, uid, link, link_addr, swarm_addr):
        self.id, self.link, self.link_addr, self.swarm_addr = uid, link, link_addr, swarm_addr


class Fleet:
    def __init__(self, path, link_overrides):
        data = load_toml(path, "fleet file")
        top = Table(path, "", data)
        fl = Table(path, "fleet.", top.get("fleet"))
        key_hex = fl.get("signing_key_hex", None)
        self.signing_key = None
        if key_hex is not None:
            try:
                self.signing_key = bytes.fromhex(key_hex)
            except (TypeError, ValueError):
                self.signing_key = None
            if self.signing_key is None or len(self.signing_key) != 32:
                fl.fail("signing_key_hex", "must be 64 hex digits (a 32-byte MAVLink 2 signing key)")
        self.sign_autopilot_links = fl.boolean("sign_autopilot_links", False)
        sw = Table(path, "swarm.", top.get("swarm"))
        self.operator_system_id = sw.integer("operator_system_id", 255, 1, 255)
        to = Table(path, "timeouts.", top.get("timeouts", {}))
        self.goal_stale_s = to.number("goal_stale_s", 1.0, 0.0, lo_open=True)
        self.goal_hold_after_s = to.number("goal_hold_after_s", 5.0, 0.0, lo_open=True)
        uavs = top.get("uav")
        if not isinstance(uavs, list) or not uavs:
            top.fail("uav", "must be a non-empty array of [[uav]] tables")
        self.uavs = {}
        for k, u in enumerate(uavs, 1):
            t = Table(path, f"[[uav]] #{k}: ", u)
            uid = t.integer("id", REQUIRED, 1, 254)
            t.where = f"[[uav]] id = {uid}: "
            if uid in self.uavs:
                t.fail("id", "duplicate UAV id")
            link = t.string("link")
            swarm = parse_host_port(t.string("swarm_addr"))
            if swarm is None:
                t.fail("swarm_addr", "must be HOST:PORT")
            if uid in link_overrides:
                link_addr = link_overrides.pop(uid)
            else:
                scheme, _, rest = link.partition(":")
                link_addr = parse_host_port(rest) if scheme in ("udpout", "udp") else None
                if link_addr is None:
                    t.fail("link", f"{link!r}: the player reaches an autopilot only at a UDP address "
                                   "(udpout:HOST:PORT); give it with --link "
                                   f"{uid}=HOST:PORT")
            self.uavs[uid] = FleetUav(uid, link, link_addr, swarm)
        if link_overrides:
            raise BadInput(f"--link: no UAV {sorted(link_overrides)[0]} in {path}")


# ---------------------------------------------------------------------------------------------
# The script

class Action:
    kind = ""
    keys = ("type", "at_s")

    def __init__(self, num, t, fleet):
        self.num = num
        self.at_s = t.number("at_s", REQUIRED, 0.0)
        self.started = False
        self.done = False
        self.failed = None  # why, when it failed

    def describe(self):
        return f"#{self.num} {self.kind} at {self.at_s:g} s"

    def uav_key(self, t, fleet):
        uid = t.integer("uav", REQUIRED, 1, 254)
        if uid not in fleet.uavs:
            t.fail("uav", f"no UAV {uid} in the fleet file (ids: {', '.join(map(str, sorted(fleet.uavs)))})")
        return uid

    def until_key(self, t):
        until = t.number("until_s")
        if until <= self.at_s:
            t.fail("until_s", f"must be later than at_s ({self.at_s:g}), got {until:g}")
        return until

    def start(self, p, ts):
        self.started = True

    def poll(self, p, ts):
        pass

    def next_due(self):
        """Script time of the next scheduled send, or None."""
        return None


class Stream(Action):
    """Sends something at rate_hz of simulated time from at_s to until_s (on the grid at_s + k/rate)."""

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
        self.until_s = self.until_key(t)
        self.next_t = self.at_s
        self.sent = 0

    def poll(self, p, ts):
        if self.done or ts < self.next_t:
            return
        period = 1.0 / self.rate_hz
        if ts > self.until_s + 0.5 * period:  # started (or stalled) past the window
            self.done = True
            self.finish(p, ts)
            return
        self.send(p, ts)
        self.sent += 1
        # The next grid time at least 3/4 of a period from now: a player starved of CPU skips
        # reports, it never bursts them (the daemons need reports 0.05..2 s apart).
        k = math.ceil((ts + 0.75 * period - self.at_s) / period - 1e-9)
        self.next_t = self.at_s + k * period
        if self.next_t > self.until_s + 1e-9:
            self.done = True
            self.finish(p, ts)

    def next_due(self):
        return None if self.done else self.next_t


class Obstacle(Stream):
    kind = "obstacle"
    keys = Action.keys + ("until_s", "id", "center", "velocity", "radius", "rate_hz")

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
        self.id = t.integer("id", REQUIRED, 0, 65534)
        self.center = t.vec3("center")
        self.velocity = t.vec3("velocity", [0.0, 0.0, 0.0])
        self.radius = t.number("radius", REQUIRED, 0.0, lo_open=True)
        self.rate_hz = t.number("rate_hz", 10.0, *OBSTACLE_RATE_HZ)

    def describe(self):
        return (f"#{self.num} obstacle {self.id} r={self.radius:g} m from {self.at_s:g} to "
                f"{self.until_s:g} s at {self.rate_hz:g} Hz")

    def position(self, ts):
        dt = ts - self.at_s
        return tuple(c + v * dt for c, v in zip(self.center, self.velocity))

    def send(self, p, ts):
        pos = self.position(ts)
        n, e, d = enu_to_ned(pos)
        tb = p.time_boot_ms(ts)
        for dmn in p.daemons.values():
            dmn.send(lambda mav: mav.obstacle_distance_3d_send(
                tb, mavlink.MAV_DISTANCE_SENSOR_UNKNOWN, mavlink.MAV_FRAME_LOCAL_NED, self.id,
                n, e, d, self.radius, self.radius))
        p.log("obstacle", self, ts, obstacle_id=self.id, pos=pos, vel=self.velocity, radius=self.radius,
              detail=f"to {len(p.daemons)} daemons")

    def finish(self, p, ts):
        p.log("obstacle_end", self, ts, obstacle_id=self.id, radius=self.radius,
              detail=f"{self.sent} reports; the daemons drop it {p.fleet.goal_hold_after_s:g} s after the last")


class GoalOverride(Stream):
    kind = "goal_override"
    keys = Action.keys + ("until_s", "uav", "position", "velocity", "rate_hz")

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
        self.uav = self.uav_key(t, fleet)
        self.position0 = t.vec3("position")
        self.velocity = t.vec3("velocity", [0.0, 0.0, 0.0])
        self.rate_hz = t.number("rate_hz", 10.0, *GOAL_RATE_HZ)
        if 1.0 / self.rate_hz >= fleet.goal_stale_s:
            t.fail("rate_hz", f"{self.rate_hz:g} Hz is too slow: the daemon follows an override only "
                              f"while it is fresher than timeouts.goal_stale_s = {fleet.goal_stale_s:g} s")

    def describe(self):
        return f"#{self.num} goal_override uav {self.uav} from {self.at_s:g} to {self.until_s:g} s"

    def send(self, p, ts):
        dt = ts - self.at_s
        pos = tuple(c + v * dt for c, v in zip(self.position0, self.velocity))
        n, e, d = enu_to_ned(pos)
        vn, ve, vd = enu_to_ned(self.velocity)
        tb = p.time_boot_ms(ts)
        p.daemons[self.uav].send(lambda mav: mav.set_position_target_local_ned_send(
            tb, self.uav, COMP_ONBOARD, mavlink.MAV_FRAME_LOCAL_NED, GOAL_TYPE_MASK,
            n, e, d, vn, ve, vd, 0.0, 0.0, 0.0, 0.0, 0.0))
        p.log("goal", self, ts, uav=self.uav, pos=pos, vel=self.velocity)

    def finish(self, p, ts):
        p.log("goal_end", self, ts, uav=self.uav, detail=f"{self.sent} goals")


class Confirmed(Action):
    """Sends a request to one autopilot and waits for its answer, resending every 0.5 s wall."""

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
        self.uav = self.uav_key(t, fleet)
        self.first_wall = None
        self.last_wall = None
        self.tries = 0

    def start(self, p, ts):
        super().start(p, ts)
        self.vehicle = p.vehicles[self.uav]
        self.first_wall = time.monotonic()
        self.attempt(p, ts)

    def attempt(self, p, ts):
        self.tries += 1
        self.last_wall = time.monotonic()
        self.request(p, ts)

    def poll(self, p, ts):
        if self.done or not self.started:
            return
        if self.answered(p, ts):
            return
        now = time.monotonic()
        if now - self.first_wall > ACK_TIMEOUT_WALL_S:
            self.fail(p, ts, f"no answer from uav {self.uav} in {ACK_TIMEOUT_WALL_S:g} s "
                             f"(wall, {self.tries} tries){self.vehicle.texts_hint()}")
        elif now - self.last_wall > ACK_RETRY_WALL_S:
            self.attempt(p, ts)

    def fail(self, p, ts, why):
        self.failed = why
        self.done = True
        p.log("error", self, ts, uav=self.uav, detail=why)
        p.say(f"error: {self.describe()}: {why}", err=True)


class TakeOut(Confirmed):
    kind = "take_out"
    keys = Action.keys + ("uav",)

    def describe(self):
        return f"#{self.num} take_out uav {self.uav} at {self.at_s:g} s"

    def request(self, p, ts):
        self.vehicle.acks.clear()
        nan = float("nan")
        self.vehicle.mav.command_long_send(self.uav, COMP_AUTOPILOT, mavlink.MAV_CMD_NAV_LAND,
                                           self.tries - 1, 0, 0, 0, nan, nan, nan, nan)
        p.log("take_out", self, ts, uav=self.uav, detail=f"MAV_CMD_NAV_LAND try {self.tries}")

    def answered(self, p, ts):
        for cmd, result in self.vehicle.acks:
            if cmd == mavlink.MAV_CMD_NAV_LAND:
                name = mavlink.enums["MAV_RESULT"][result].name if result in mavlink.enums["MAV_RESULT"] \
                    else str(result)
                p.log("take_out_ack", self, ts, uav=self.uav, detail=name)
                if result == mavlink.MAV_RESULT_ACCEPTED:
                    self.done = True
                    p.say(f"  {self.describe()}: {name}")
                else:
                    self.fail(p, ts, f"NAV_LAND refused: {name}{self.vehicle.texts_hint()}")
                return True
        return False


class LinkCut(Confirmed):
    kind = "link_cut"
    keys = Action.keys + ("uav", "duration_s")

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
        self.duration_s = t.number("duration_s", REQUIRED, 0.0, LINK_CUT_MAX_S, lo_open=True)
        self.acked_sim = None

    def describe(self):
        return f"#{self.num} link_cut uav {self.uav} at {self.at_s:g} s for {self.duration_s:g} s"

    def request(self, p, ts):
        self.vehicle.params.pop(LINK_CUT_PARAM, None)
        self.vehicle.mav.param_set_send(self.uav, COMP_AUTOPILOT, LINK_CUT_PARAM.encode(),
                                        self.duration_s, mavlink.MAV_PARAM_TYPE_REAL32)
        p.log("link_cut", self, ts, uav=self.uav, detail=f"PARAM_SET {LINK_CUT_PARAM}={self.duration_s:g} "
                                                          f"try {self.tries}")

    def answered(self, p, ts):
        if self.acked_sim is None:
            v = self.vehicle.params.get(LINK_CUT_PARAM)
            if v is None:
                return False
            if abs(v - self.duration_s) > 1e-3:
                self.fail(p, ts, f"{LINK_CUT_PARAM} reads {v:g}, not {self.duration_s:g}"
                                 f"{self.vehicle.texts_hint()}")
                return True
            self.acked_sim = p.sim_now()
            p.log("link_cut_ack", self, ts, uav=self.uav, detail=f"{LINK_CUT_PARAM}={v:g}")
            self.vehicle.watch = self
            self.vehicle.silent_until_sim = self.acked_sim + self.duration_s
            return True
        # Acked: wait for the telemetry to come back after a gap.
        if self.done:
            return True
        if p.sim_now() > self.acked_sim + self.duration_s + max(5.0, self.duration_s):
            self.vehicle.watch = None
            self.fail(p, ts, "the telemetry did not stop and come back "
                             f"(longest gap {self.vehicle.max_gap_since_watch:.2f} s)")
        return True

    def poll(self, p, ts):
        if self.acked_sim is not None:
            self.answered(p, ts)  # no resends once acked
        else:
            super().poll(p, ts)

    def restored(self, p, last_sim, first_sim):
        self.vehicle.watch = None
        self.done = True
        ts = p.script_time()
        p.log("link_restored", self, ts, uav=self.uav,
              detail=f"silent_s={first_sim - last_sim:.3f} last_before={last_sim:.3f} first_after={first_sim:.3f}")
        p.say(f"  {self.describe()}: telemetry back after {first_sim - last_sim:.2f} s")


ACTION_TYPES = {c.kind: c for c in (Obstacle, TakeOut, GoalOverride, LinkCut)}


class Script:
    def __init__(self, path, fleet):
        data = load_toml(path, "script")
        top = Table(path, "", data)
        top.only(("clock", "airborne_alt_m", "action"))
        self.clock = top.choice("clock", ("airborne", "start", "sim"), "airborne")
        self.airborne_alt_m = top.number("airborne_alt_m", 1.0, 0.0, lo_open=True)
        raw = top.get("action")
        if not isinstance(raw, list) or not raw:
            top.fail("action", "must be a non-empty array of [[action]] tables")
        self.actions = []
        for k, a in enumerate(raw, 1):
            t = Table(path, f"[[action]] #{k}: ", a)
            kind = t.choice("type", tuple(ACTION_TYPES))
            t.where = f"[[action]] #{k} ({kind}): "
            t.only(ACTION_TYPES[kind].keys)
            self.actions.append(ACTION_TYPES[kind](k, t, fleet))
        obstacles = [a for a in self.actions if isinstance(a, Obstacle)]
        for i, a in enumerate(obstacles):
            for b in obstacles[i + 1:]:
                if a.id == b.id and a.at_s <= b.until_s and b.at_s <= a.until_s:
                    raise BadInput(f"{path}: [[action]] #{b.num} (obstacle): id: obstacle {b.id} is "
                                   f"already played by action #{a.num} in an overlapping window")
        cuts = sorted((a for a in self.actions if isinstance(a, LinkCut)), key=lambda a: a.at_s)
        for i, a in enumerate(cuts):
            for b in cuts[i + 1:]:
                if a.uav == b.uav and b.at_s <= a.at_s + a.duration_s:
                    raise BadInput(f"{path}: [[action]] #{b.num} (link_cut): at_s: uav {b.uav}'s link is "
                                   f"still cut by action #{a.num} then (nothing reaches it)")


def enu_to_ned(v):
    """Fleet ENU (x east, y north, z up) -> MAVLink NED (n, e, d) = (y, x, -z)."""
    return v[1], v[0], -v[2]


# ---------------------------------------------------------------------------------------------
# Network

class Datagrams:
    """A connected UDP socket as the `file` of a pymavlink MAVLink object."""

    def __init__(self, addr):
        host, port = addr
        try:
            info = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
        except socket.gaierror as e:
            raise BadInput(f"cannot resolve {host}:{port}: {e}") from None
        self.sock = socket.socket(info[0], socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sock.connect(info[4])
        self.addr = f"{host}:{port}"
        self.refused = 0

    def write(self, buf):
        try:
            self.sock.send(buf)
        except (ConnectionRefusedError, BlockingIOError, OSError):
            self.refused += 1

    def recv_all(self):
        """Every datagram waiting, each with the wall time it was read."""
        out = []
        while True:
            try:
                out.append((self.sock.recv(65536), time.monotonic()))
            except BlockingIOError:
                return out
            except ConnectionRefusedError:
                self.refused += 1
            except OSError:
                return out


def new_mav(dgrams, sysid, key):
    mav = mavlink.MAVLink(dgrams, srcSystem=sysid, srcComponent=COMP_GCS)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.link_id = 0
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = int((max(time.time(), 1420070400) - 1420070400) * 100_000)
    return mav


class Daemon:
    """One daemon's swarm address."""

    def __init__(self, uav, sysid, key):
        self.uav = uav
        self.dg = Datagrams(uav.swarm_addr)
        self.mav = new_mav(self.dg, sysid, key)
        self.warned_refused = 0
        self.next_warn = 0.0

    def send(self, f):
        f(self.mav)


class Vehicle:
    """One autopilot, reached as a GCS."""

    def __init__(self, uav, sysid, key):
        self.uav = uav
        self.id = uav.id
        self.dg = Datagrams(uav.link_addr)
        self.mav = new_mav(self.dg, sysid, key)
        self.heard_wall = None
        self.last_tb = None  # latest telemetry time, simulated s
        self.rel_alt = None
        self.acks = []
        self.params = {}
        self.texts = []
        self.watch = None  # a LinkCut waiting for the telemetry gap
        self.max_gap_since_watch = 0.0
        self.silent_until_sim = None

    def texts_hint(self):
        return f" (last STATUSTEXT: {self.texts[-1]!r})" if self.texts else ""

    def on_message(self, p, m, wall):
        if m.get_type() == "BAD_DATA" or m.get_srcSystem() != self.id:
            return
        self.heard_wall = wall
        t = m.get_type()
        if t in CLOCK_MSGS:
            tb = m.time_boot_ms / 1000.0
            p.clock.observe(tb, wall)
            if self.last_tb is not None and tb > self.last_tb:
                gap = tb - self.last_tb
                if self.watch is not None:
                    self.max_gap_since_watch = max(self.max_gap_since_watch, gap)
                    if gap > 0.5 * self.watch.duration_s:
                        self.watch.restored(p, self.last_tb, tb)
            if self.last_tb is None or tb > self.last_tb:
                self.last_tb = tb
            if t == "GLOBAL_POSITION_INT":
                self.rel_alt = m.relative_alt / 1000.0
                p.on_altitude(self, tb)
        elif t == "COMMAND_ACK":
            self.acks.append((m.command, m.result))
        elif t == "PARAM_VALUE":
            pid = m.param_id.decode(errors="replace") if isinstance(m.param_id, bytes) else m.param_id
            self.params[pid] = m.param_value
        elif t == "STATUSTEXT":
            self.texts.append(m.text)


class SimClock:
    """The vehicles' simulated clock from their telemetry: sim = offset + scale * wall, the offset
    taken from the least delayed message seen (the largest time_boot_ms - scale * wall)."""

    def __init__(self, scale):
        self.scale = scale
        self.offset = None
        self.first = None
        self.rate_checked = False

    def observe(self, tb, wall):
        off = tb - self.scale * wall
        if self.offset is None or off > self.offset:
            self.offset = off
        if self.first is None:
            self.first = (wall, tb)
        elif not self.rate_checked and wall - self.first[0] >= RATE_CHECK_WALL_S:
            rate = (tb - self.first[1]) / (wall - self.first[0])
            self.rate_checked = True
            if not 0.8 <= rate / self.scale <= 1.25:
                raise BadInput(f"--time-scale {self.scale:g}: the vehicles' clock runs x{rate:.2f} "
                               "faster than the wall clock; give the stack's --time-scale")

    def now(self, wall):
        return None if self.offset is None else self.offset + self.scale * wall


# ---------------------------------------------------------------------------------------------
# The player

class Player:
    def __init__(self, script, fleet, scale, log_path, timeout_s, lost_after_s, quiet):
        self.script, self.fleet, self.scale = script, fleet, scale
        self.timeout_s, self.lost_after_s, self.quiet = timeout_s, lost_after_s, quiet
        sysid = fleet.operator_system_id
        ap_key = fleet.signing_key if fleet.sign_autopilot_links else None
        self.vehicles = {u.id: Vehicle(u, sysid, ap_key) for u in fleet.uavs.values()}
        self.daemons = {u.id: Daemon(u, sysid, fleet.signing_key) for u in fleet.uavs.values()}
        self.clock = SimClock(scale)
        self.t0 = 0.0 if script.clock == "sim" else None  # script clock start, simulated s
        self.wall0 = time.monotonic()
        self.next_hello = 0.0
        self.log_file = None
        self.log_writer = None
        if log_path:
            try:
                self.log_file = open(log_path, "w", newline="", buffering=1)
            except OSError as e:
                raise BadInput(f"--log {log_path}: {e}") from None
            self.log_writer = csv.writer(self.log_file)
            self.log_writer.writerow(LOG_HEADER)

    def say(self, text, err=False):
        if err:
            print(text, file=sys.stderr, flush=True)
        elif not self.quiet:
            print(text, flush=True)

    # --- clocks
    def sim_now(self):
        return self.clock.now(time.monotonic())

    def script_time(self):
        s = self.sim_now()
        return None if s is None or self.t0 is None else s - self.t0

    def time_boot_ms(self, ts):
        """time_boot_ms of what is sent for script time ts: the vehicles' simulated time, ms."""
        return max(0, int(round((self.t0 + ts) * 1000))) & 0xFFFFFFFF

    # --- log
    def log(self, event, action, ts, uav="", obstacle_id="", pos=None, vel=None, radius="", detail=""):
        if self.log_writer is None:
            return
        # Positions are computed for script time ts: log the simulated time that ts stands for.
        sim = self.sim_now() if ts is None or self.t0 is None else self.t0 + ts
        f = lambda v: "" if v is None else f"{v:.4f}"  # noqa: E731
        pos = pos or (None, None, None)
        vel = vel or (None, None, None)
        self.log_writer.writerow([
            f(ts), f(sim), f(time.monotonic() - self.wall0), event,
            "" if action is None else action.num, uav, obstacle_id,
            *(f(v) for v in pos), *(f(v) for v in vel),
            f(radius) if radius != "" else "", detail,
        ])

    # --- start conditions
    def on_altitude(self, vehicle, tb):
        if self.t0 is not None or self.script.clock != "airborne":
            return
        alt = self.script.airborne_alt_m
        if all(v.rel_alt is not None and v.rel_alt > alt for v in self.vehicles.values()):
            self.start_clock(tb, f"airborne: every UAV above {alt:g} m")

    def start_clock(self, sim_t0, why):
        self.t0 = sim_t0
        self.say(f"script clock started at sim t = {sim_t0:.2f} s ({why})")
        self.log("clock_start", None, self.script_time(), detail=self.script.clock)

    def check_start(self, wall):
        heard = all(v.heard_wall is not None for v in self.vehicles.values())
        if heard and self.t0 is None and self.script.clock == "start" and self.clock.rate_checked:
            self.start_clock(self.sim_now(), "start: every UAV heard")
        if self.t0 is not None and heard:
            return
        if wall - self.wall0 > self.timeout_s:
            silent = [v for v in self.vehicles.values() if v.heard_wall is None]
            if silent:
                v = silent[0]
                why = "connection refused: nothing listens there" if v.dg.refused else "no answer"
                raise PlayError(
                    f"the stack is not reachable: no telemetry from uav {v.id} at {v.dg.addr} "
                    f"({why}) in {self.timeout_s:g} s; {len(silent)} of {len(self.vehicles)} UAVs silent. "
                    "Is the stack running (e.g. aviary sitl ... --out DIR) and is this its fleet file?")
            low = [v for v in self.vehicles.values()
                   if v.rel_alt is None or v.rel_alt <= self.script.airborne_alt_m]
            v = low[0]
            alt = "no altitude yet" if v.rel_alt is None else f"at {v.rel_alt:.2f} m"
            raise PlayError(f"clock = \"airborne\": uav {v.id} not above {self.script.airborne_alt_m:g} m "
                            f"after {self.timeout_s:g} s ({alt}); {len(low)} UAVs still low")

    def check_lost(self, wall):
        sim = self.sim_now()
        alive = 0
        for v in self.vehicles.values():
            if v.heard_wall is not None and wall - v.heard_wall <= self.lost_after_s:
                alive += 1
            elif v.silent_until_sim is not None and sim is not None and sim < v.silent_until_sim + 2.0:
                alive += 1  # cut on purpose
        if alive == 0:
            raise PlayError(f"lost the stack: no telemetry from any UAV for {self.lost_after_s:g} s "
                            "(did it stop?)")

    # --- I/O
    def hello(self, wall):
        if wall < self.next_hello:
            return
        self.next_hello = wall + HELLO_PERIOD_WALL_S
        for v in self.vehicles.values():
            v.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                 mavlink.MAV_STATE_ACTIVE)
        for d in self.daemons.values():
            if d.dg.refused > d.warned_refused and wall >= d.next_warn:
                self.say(f"warning: uav {d.uav.id}'s daemon at {d.dg.addr} refuses datagrams "
                         f"({d.dg.refused} so far): not running (yet)?", err=True)
                d.warned_refused = d.dg.refused
                d.next_warn = wall + 10.0
            d.dg.recv_all()  # collects ICMP errors; daemons send nothing to us

    def pump(self, timeout):
        socks = {v.dg.sock: v for v in self.vehicles.values()}
        try:
            ready, _, _ = select.select(list(socks), [], [], max(0.0, timeout))
        except InterruptedError:
            return
        for s in ready:
            v = socks[s]
            for data, wall in v.dg.recv_all():
                try:
                    msgs = v.mav.parse_buffer(data) or []
                except mavlink.MAVError:
                    continue
                for m in msgs:
                    v.on_message(self, m, wall)

    # --- main loop
    def run(self):
        acts = sorted(self.script.actions, key=lambda a: a.at_s)
        self.say(f"playing {len(acts)} actions (clock {self.script.clock}, x{self.scale:g}) against "
                 f"{len(self.vehicles)} UAVs")
        while True:
            wall = time.monotonic()
            self.hello(wall)
            self.check_start(wall)
            # No action before the vehicles' clock is known to run at --time-scale.
            ts = self.script_time() if self.clock.rate_checked else None
            if ts is not None:
                for a in acts:
                    if not a.started and ts >= a.at_s:
                        self.say(f"  t = {ts:7.2f} s: {a.describe()}")
                        a.start(self, ts)
                    if a.started and not a.done:
                        a.poll(self, ts)
                if all(a.done for a in acts):
                    break
            if self.t0 is not None:
                self.check_lost(wall)
            # Sleep until the next scheduled send (in wall time), at most 20 ms.
            wait = 0.02
            if ts is not None:
                dues = [a.at_s for a in acts if not a.started]
                dues += [d for d in (a.next_due() for a in acts if a.started) if d is not None]
                if dues:
                    wait = min(wait, (min(dues) - ts) / self.scale)
            self.pump(wait)
        failed = [a for a in acts if a.failed]
        for a in failed:
            self.say(f"FAILED {a.describe()}: {a.failed}", err=True)
        self.say(f"done: {len(acts) - len(failed)} of {len(acts)} actions played"
                 + (f", {len(failed)} failed" if failed else ""))
        return EXIT_FAILED if failed else EXIT_OK

    def close(self):
        if self.log_file is not None:
            self.log_file.close()


def parse_link_override(text):
    uid, sep, addr = text.partition("=")
    hp = parse_host_port(addr)
    if not sep or not uid.isdigit() or hp is None:
        raise argparse.ArgumentTypeError(f"{text!r}: expected ID=HOST:PORT")
    return int(uid), hp


def main(argv=None):
    ap = argparse.ArgumentParser(
        prog="scenario_player.py", description=__doc__.split("\n", 1)[0],
        epilog=__doc__.split("\n", 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("script", help="the scenario script (TOML), see below")
    ap.add_argument("--fleet", required=True, help="the stack's fleet file, e.g. DIR/fleet.toml of aviary sitl")
    ap.add_argument("--time-scale", type=float, default=1.0,
                    help="the stack's time scale: simulated seconds per wall second (1)")
    ap.add_argument("--log", help="CSV of every action and every obstacle/goal sent (see below)")
    ap.add_argument("--timeout", type=float, default=60.0,
                    help="wall seconds to reach every UAV and start the script clock (60)")
    ap.add_argument("--lost-after", type=float, default=5.0,
                    help="wall seconds without telemetry from any UAV before giving up (5)")
    ap.add_argument("--link", action="append", type=parse_link_override, default=[], metavar="ID=HOST:PORT",
                    help="reach UAV ID's autopilot at this UDP address instead of its fleet `link`; repeatable")
    ap.add_argument("--check", action="store_true", help="only validate the script against the fleet file")
    ap.add_argument("-q", "--quiet", action="store_true", help="errors only")
    args = ap.parse_args(argv)
    player = None
    try:
        if not (math.isfinite(args.time_scale) and 0 < args.time_scale <= 100):
            raise BadInput(f"--time-scale must be in (0, 100], got {args.time_scale:g}")
        for name in ("timeout", "lost_after"):
            v = getattr(args, name)
            if not (math.isfinite(v) and v > 0):
                raise BadInput(f"--{name.replace('_', '-')} must be > 0, got {v:g}")
        fleet = Fleet(args.fleet, dict(args.link))
        script = Script(args.script, fleet)
        if args.check:
            print(f"{args.script}: {len(script.actions)} actions, valid for {args.fleet}")
            return EXIT_OK
        player = Player(script, fleet, args.time_scale, args.log, args.timeout, args.lost_after, args.quiet)
        return player.run()
    except BadInput as e:
        print(f"scenario_player: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PlayError as e:
        if player is not None:
            player.log("error", None, player.script_time(), detail=str(e))
        print(f"scenario_player: {e}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("scenario_player: interrupted", file=sys.stderr)
        return EXIT_FAILED
    finally:
        if player is not None:
            player.close()


if __name__ == "__main__":
    sys.exit(main())
