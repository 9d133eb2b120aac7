"""The command: its options, the checks of its input, the report (JSON and the one-line verdict)
and the exit status. The tool's documentation (the argparse description) is the docstring of
tools/flight_replayer.py, which hands it to main().
"""
import argparse
import json
import math
import os
import sys
from pathlib import Path

from . import BadInput
from .compare import ACCEL_ONLY, compare, stats, travel
from .fleet import load_fleet
from .recording import Recording, clock_fit, host_tlogs, input_arrivals, unique_states, windows
from .replay import run_replay

EXIT_PASS, EXIT_MISMATCH, EXIT_BAD_INPUT = 0, 1, 2
# Defaults of the comparison; README "Flight replay (pymavlink)" says how they were chosen.
DEFAULT_TOL_P95 = 0.1
DEFAULT_TOL_MAX = 1.0
DEFAULT_MIN_COVERAGE = 0.95
DEFAULT_MIN_SETPOINTS = 250
DEFAULT_END_MARGIN_S = 0.5
REPO_ROOT = Path(__file__).resolve().parents[2]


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


def parse_tolerance(s):
    parts = s.split(",")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r}: expected P95 or P95,MAX in m/s^2") from None
    if len(vals) not in (1, 2) or not all(v > 0 and math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"{s!r}: expected P95 or P95,MAX, both > 0")
    return (vals[0], vals[1] if len(vals) == 2 else max(DEFAULT_TOL_MAX, vals[0]))


def main(argv=None, description=None):
    """Runs the tool on argv (default sys.argv[1:]); returns the exit status. description: the
    --help text above the options (tools/flight_replayer.py passes its docstring)."""
    ap = argparse.ArgumentParser(prog="flight_replayer.py", description=description,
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
        rec = Recording(tlog, args.uav, host_tlogs(tlog.parent, args.uav))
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
