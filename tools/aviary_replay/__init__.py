"""The flight replayer's package (run it as tools/flight_replayer.py, whose docstring and --help
document the tool), and BadInput, the error of every stage that ends in exit status 2.

- recording.py: reading a .tlog, splitting it by sender, putting it on the recorded daemon's clock;
- fleet.py: the fleet file, read and rewritten onto the replayer's sockets (TOML out);
- replay.py: the live replay: sockets, the daemon process, the schedule, live ACKs, re-signing;
- compare.py: the setpoints and their comparison with the tolerance (pure, stdlib only);
- cli.py: the options, the report, the verdict and the exit status.
"""


class BadInput(Exception):
    """The recording, fleet file or options cannot be replayed (exit 2)."""
