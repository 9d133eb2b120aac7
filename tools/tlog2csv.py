#!/usr/bin/env python3
"""Convert an Aviary .tlog into a trajectory.csv (header `t,id,x,y,z,vx,vy,vz`, fleet ENU).

The positions are the daemons' swarm state messages: LOCAL_POSITION_NED sent by each UAV's
companion (component 191) in the *fleet* NED frame. Any log that heard the swarm works: the
coordinator's, or any daemon's. Rows are resampled onto a fixed grid (every --dt seconds, from the
first time every UAV has been heard), each UAV taking its latest state at or before the grid time,
so recorded flights go through the same checks and plots as simulated ones.

Times in a .tlog are wall-clock; with --time-scale K (the stack ran K times faster than real
time) they are stretched back into simulated seconds.

    python3 tools/tlog2csv.py out/case2/tlogs/coordinator.tlog out/case2/recorded.csv --time-scale 5
"""
import argparse
import os
import sys

os.environ.setdefault("MAVLINK20", "1")
try:
    from pymavlink import mavutil  # noqa: E402
except ImportError:
    sys.exit("tlog2csv: needs pymavlink: pip install pymavlink "
             "(or use .venv/bin/python after bash scripts/test.sh)")

COMP_ONBOARD = 191


def read_states(path):
    """Yield (wall_time_s, uav_id, (x, y, z), (vx, vy, vz)) in fleet ENU from a .tlog."""
    log = mavutil.mavlink_connection(path, dialect="ardupilotmega")
    while True:
        m = log.recv_match(type="LOCAL_POSITION_NED", blocking=False)
        if m is None:
            return
        if m.get_srcComponent() != COMP_ONBOARD:
            continue  # an autopilot's own local frame, not the fleet frame
        # NED -> ENU: (x, y, z) = (e, n, -d)
        yield m._timestamp, m.get_srcSystem(), (m.y, m.x, -m.z), (m.vy, m.vx, -m.vz)


def convert(states, dt_s, time_scale):
    """Resample states onto a grid; returns (ids, rows) with rows (t, id, x, y, z, vx, vy, vz)."""
    states = sorted(states, key=lambda s: s[0])
    if not states:
        raise ValueError("no swarm state messages (LOCAL_POSITION_NED from component 191) in the log")
    ids = sorted({s[1] for s in states})
    latest = {}
    start = None
    rows = []
    k = 0
    for t_wall, uid, pos, vel in states:
        # Emit every grid time passed before this state arrived.
        while start is not None and (t_wall - start) * time_scale >= k * dt_s:
            t = k * dt_s
            for i in ids:
                p, v = latest[i]
                rows.append((t, i, *p, *v))
            k += 1
        latest[uid] = (pos, vel)
        if start is None and len(latest) == len(ids):
            start = t_wall
    return ids, rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tlog", help="input .tlog")
    ap.add_argument("csv", help="output trajectory.csv")
    ap.add_argument("--dt", type=float, default=0.1, help="sample period of the CSV, s (default 0.1)")
    ap.add_argument("--time-scale", type=float, default=1.0,
                    help="the stack's time scale K: simulated s = K x wall s (default 1)")
    args = ap.parse_args(argv)
    if not (args.dt > 0 and args.time_scale > 0):
        ap.error("--dt and --time-scale must be > 0")
    if not os.path.isfile(args.tlog):
        ap.error(f"{args.tlog}: no such file")
    try:
        ids, rows = convert(read_states(args.tlog), args.dt, args.time_scale)
    except ValueError as e:
        print(f"tlog2csv: {args.tlog}: {e}", file=sys.stderr)
        return 2
    with open(args.csv, "w") as f:
        f.write("t,id,x,y,z,vx,vy,vz\n")
        for r in rows:
            f.write("%.3f,%d,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f\n" % r)
    print(f"{args.csv}: {len(ids)} UAVs, {len(rows) // max(len(ids), 1)} samples")
    return 0


if __name__ == "__main__":
    sys.exit(main())
