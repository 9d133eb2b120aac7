"""The player's main loop: the script clock and its start, the actions run on it, the links'
sends and receives, the stack's loss, and the CSV log."""
import csv
import select
import sys
import time

from .errors import EXIT_FAILED, EXIT_OK, BadInput, PlayError
from .links import Daemon, SimClock, Vehicle
from .mav import mavlink

HELLO_PERIOD_WALL_S = 1.0

LOG_HEADER = ["script_t", "sim_t", "wall_t", "event", "action", "uav", "obstacle_id",
              "x", "y", "z", "vx", "vy", "vz", "radius", "detail"]


class Player:
    """Plays a script's actions against the fleet's stack; run() returns the exit code."""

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
