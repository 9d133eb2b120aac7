#!/usr/bin/env python3
"""The scenario player's command, `python tools/scenario_player.py SCRIPT.toml --fleet DIR/fleet.toml`:
runs the package aviary_player next to this file, from any working directory (its --help, the
docstring of aviary_player/__init__.py, documents the options and the script file)."""
import os
import sys

_TOOLS = os.path.dirname(os.path.realpath(__file__))
if _TOOLS not in sys.path:
    sys.path.insert(0, _TOOLS)

from aviary_player.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
