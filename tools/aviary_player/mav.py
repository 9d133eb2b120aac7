"""pymavlink, imported here only (MAVLink 2, with a clear message when it is missing), and the
MAVLink ids and encodings the player speaks with."""
import os
import sys

os.environ.setdefault("MAVLINK20", "1")
try:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink
except ImportError:
    sys.exit("scenario_player: needs pymavlink: pip install pymavlink "
             "(or use .venv/bin/python after bash scripts/test.sh)")

COMP_GCS = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190: the player's component
COMP_AUTOPILOT = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1
COMP_ONBOARD = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191: the daemons
GOAL_TYPE_MASK = 0x0DC0  # position + velocity, as the coordinator's goals
LINK_CUT_PARAM = "SIM_LINK_CUT_S"
# Telemetry messages whose time_boot_ms is the vehicle's (simulated) clock.
CLOCK_MSGS = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE")


def enu_to_ned(v):
    """Fleet ENU (x east, y north, z up) -> MAVLink NED (n, e, d) = (y, x, -z)."""
    return v[1], v[0], -v[2]
