"""The action runners: how each script action is played against the stack on the script clock
(the streams of obstacle reports and goals) and confirmed (take-outs and link cuts). Each runner
is its script.py class (which reads the table) with the playing state and the sends mixed in."""
import math
import time

from . import script
from .mav import COMP_AUTOPILOT, COMP_ONBOARD, GOAL_TYPE_MASK, LINK_CUT_PARAM, enu_to_ned, mavlink

ACK_RETRY_WALL_S = 0.5
ACK_TIMEOUT_WALL_S = 5.0


class Runner:
    """The playing state of an action; comes first in a runner's bases, before its script class."""

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
        self.started = False
        self.done = False
        self.failed = None  # why, when it failed

    def start(self, p, ts):
        self.started = True

    def poll(self, p, ts):
        pass

    def next_due(self):
        """Script time of the next scheduled send, or None."""
        return None


class Stream(Runner):
    """Sends something at rate_hz of simulated time from at_s to until_s (on the grid at_s + k/rate)."""

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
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


class Obstacle(Stream, script.Obstacle):
    """OBSTACLE_DISTANCE_3D reports to every daemon."""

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


class GoalOverride(Stream, script.GoalOverride):
    """Goals (SET_POSITION_TARGET_LOCAL_NED, as the coordinator's) to one daemon."""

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


class Confirmed(Runner):
    """Sends a request to one autopilot and waits for its answer, resending every 0.5 s wall."""

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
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


class TakeOut(Confirmed, script.TakeOut):
    """MAV_CMD_NAV_LAND to one autopilot, until its COMMAND_ACK."""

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


class LinkCut(Confirmed, script.LinkCut):
    """SIM_LINK_CUT_S set on one autopilot (sitl_mock), until the echo and then the telemetry's
    gap and return."""

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
        self.acked_sim = None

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


# The runners by `type`, in script.ACTION_TYPES's order (Script(..., ACTION_TYPES) builds them).
ACTION_TYPES = {c.kind: c for c in (Obstacle, TakeOut, GoalOverride, LinkCut)}

