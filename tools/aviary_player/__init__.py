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
  listens to the telemetry, which gives it the vehicles' simulated clock and altitude; signed
  with the fleet key, as the daemons sign these links, unless `sign_autopilot_links = false`.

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
# The package's modules, each owning one part (the docstring above is the --help text, see cli.py):
#   errors.py   the two failures (bad input, exit 2; the stack unreachable or lost, exit 1)
#   mav.py      pymavlink (checked at import) and the MAVLink ids the player sends with
#   tables.py   strict reading of TOML tables (unknown keys, typed values)
#   fleet.py    the fleet file, only what the player needs
#   script.py   the script file: its schema, every action's keys, the checks across actions
#   actions.py  the action runners: what each action sends, when, and how it is confirmed
#   links.py    the UDP links (signed), to the daemons and the autopilots, and the vehicles' clock
#   player.py   the main loop: the script clock, sends and receives, the CSV log
#   cli.py      the command line (tools/scenario_player.py runs it)
