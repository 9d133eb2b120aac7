"""The command line: options, their checks, and the exit codes (0 played, 1 failed, 2 bad input);
the --help text is the package's docstring."""
import argparse
import math
import sys

from . import __doc__ as USAGE
from .actions import ACTION_TYPES
from .errors import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, BadInput, PlayError
from .fleet import Fleet, parse_host_port
from .player import Player
from .script import Script


def parse_link_override(text):
    uid, sep, addr = text.partition("=")
    hp = parse_host_port(addr)
    if not sep or not uid.isdigit() or hp is None:
        raise argparse.ArgumentTypeError(f"{text!r}: expected ID=HOST:PORT")
    return int(uid), hp


def main(argv=None):
    ap = argparse.ArgumentParser(
        prog="scenario_player.py", description=USAGE.split("\n", 1)[0],
        epilog=USAGE.split("\n", 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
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
        script = Script(args.script, fleet, ACTION_TYPES)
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
