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
and counted. So are those within 4 ticks of a switch of the law in either run (a tick-to-tick
jump of 4 m/s^2 or more: the pigeon term steps at the detection range, and which side of it a
tick falls on is decided by sub-millimetre differences; a 100 ms flip in one run may be absent
from the other). The replay passes when the p95 and the max of the difference are within
--tolerance, at least --min-coverage of the recorded setpoints have a replayed one within a
control period, at most a quarter of the setpoints were left out for late inputs and at most a
fifth for switches, and the setpoint kinds (acceleration vs zero-velocity hold) agree.

The report (--out) also holds the take-off comparison, the distance flown, the commands and how
they were answered, the replay's timing (send lateness, the new daemon's clock fit, and how much
later than the recorded daemon it took in its inputs, from its own tlog in --work).

Exit status: 0 the replay matches, 1 it does not (or the daemon died), 2 bad input (missing or
unreadable recording, too short a flight, unknown UAV, no daemon binary, a fleet file the daemon
rejects).
"""
# The code is the package aviary_replay/ next to this file (its __init__.py lists the modules);
# this file is the command users run, and the names tests/python/test_flight_replay.py uses.
import sys
from pathlib import Path

_TOOLS_DIR = str(Path(__file__).resolve().parent)  # found from any working directory
if _TOOLS_DIR not in sys.path:
    sys.path.insert(0, _TOOLS_DIR)

# Without pymavlink, importing the package exits with a message saying how to install it.
from aviary_replay import cli  # noqa: E402
from aviary_replay.compare import ACCEL_ONLY, Setpoint, compare  # noqa: E402
from aviary_replay.fleet import replay_fleet, toml_dump  # noqa: E402

__all__ = ["main", "ACCEL_ONLY", "Setpoint", "compare", "replay_fleet", "toml_dump"]


def main(argv=None):
    """Runs the replayer on argv (default sys.argv[1:]); returns the exit status."""
    return cli.main(argv, description=__doc__)


if __name__ == "__main__":
    sys.exit(main())
