"""The scenario script file: its strict schema (the top-level keys, every action type's keys and
values, read in file order) and the checks across actions. No MAVLink here: actions.py plays them."""
from .errors import BadInput
from .tables import REQUIRED, Table, load_toml

OBSTACLE_RATE_HZ = (0.5, 10.0)
GOAL_RATE_HZ = (0.5, 50.0)
LINK_CUT_MAX_S = 3600.0


class Action:
    """One [[action]] table as the script gives it, numbered #1, #2, ... in file order. Each type
    reads its keys in the order below, so that the first bad one is the one named."""
    kind = ""
    keys = ("type", "at_s")

    def __init__(self, num, t, fleet):
        self.num = num
        self.at_s = t.number("at_s", REQUIRED, 0.0)

    def describe(self):
        return f"#{self.num} {self.kind} at {self.at_s:g} s"

    def uav_key(self, t, fleet):
        uid = t.integer("uav", REQUIRED, 1, 254)
        if uid not in fleet.uavs:
            t.fail("uav", f"no UAV {uid} in the fleet file (ids: {', '.join(map(str, sorted(fleet.uavs)))})")
        return uid

    def until_key(self, t):
        until = t.number("until_s")
        if until <= self.at_s:
            t.fail("until_s", f"must be later than at_s ({self.at_s:g}), got {until:g}")
        return until


class Obstacle(Action):
    kind = "obstacle"
    keys = Action.keys + ("until_s", "id", "center", "velocity", "radius", "rate_hz")

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
        self.until_s = self.until_key(t)
        self.id = t.integer("id", REQUIRED, 0, 65534)
        self.center = t.vec3("center")
        self.velocity = t.vec3("velocity", [0.0, 0.0, 0.0])
        self.radius = t.number("radius", REQUIRED, 0.0, lo_open=True)
        self.rate_hz = t.number("rate_hz", 10.0, *OBSTACLE_RATE_HZ)

    def describe(self):
        return (f"#{self.num} obstacle {self.id} r={self.radius:g} m from {self.at_s:g} to "
                f"{self.until_s:g} s at {self.rate_hz:g} Hz")

    def position(self, ts):
        dt = ts - self.at_s
        return tuple(c + v * dt for c, v in zip(self.center, self.velocity))


class GoalOverride(Action):
    kind = "goal_override"
    keys = Action.keys + ("until_s", "uav", "position", "velocity", "rate_hz")

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
        self.until_s = self.until_key(t)
        self.uav = self.uav_key(t, fleet)
        self.position0 = t.vec3("position")
        self.velocity = t.vec3("velocity", [0.0, 0.0, 0.0])
        self.rate_hz = t.number("rate_hz", 10.0, *GOAL_RATE_HZ)
        if 1.0 / self.rate_hz >= fleet.goal_stale_s:
            t.fail("rate_hz", f"{self.rate_hz:g} Hz is too slow: the daemon follows an override only "
                              f"while it is fresher than timeouts.goal_stale_s = {fleet.goal_stale_s:g} s")

    def describe(self):
        return f"#{self.num} goal_override uav {self.uav} from {self.at_s:g} to {self.until_s:g} s"


class TakeOut(Action):
    kind = "take_out"
    keys = Action.keys + ("uav",)

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
        self.uav = self.uav_key(t, fleet)

    def describe(self):
        return f"#{self.num} take_out uav {self.uav} at {self.at_s:g} s"


class LinkCut(Action):
    kind = "link_cut"
    keys = Action.keys + ("uav", "duration_s")

    def __init__(self, num, t, fleet):
        super().__init__(num, t, fleet)
        self.uav = self.uav_key(t, fleet)
        self.duration_s = t.number("duration_s", REQUIRED, 0.0, LINK_CUT_MAX_S, lo_open=True)

    def describe(self):
        return f"#{self.num} link_cut uav {self.uav} at {self.at_s:g} s for {self.duration_s:g} s"


# The action types by `type`, in the order the schema error lists them.
ACTION_TYPES = {c.kind: c for c in (Obstacle, TakeOut, GoalOverride, LinkCut)}


class Script:
    """A script file read strictly against the fleet. `types` are the classes built for each
    [[action]] `type`: the ones above, or subclasses of them (actions.ACTION_TYPES, to play)."""

    def __init__(self, path, fleet, types=ACTION_TYPES):
        data = load_toml(path, "script")
        top = Table(path, "", data)
        top.only(("clock", "airborne_alt_m", "action"))
        self.clock = top.choice("clock", ("airborne", "start", "sim"), "airborne")
        self.airborne_alt_m = top.number("airborne_alt_m", 1.0, 0.0, lo_open=True)
        raw = top.get("action")
        if not isinstance(raw, list) or not raw:
            top.fail("action", "must be a non-empty array of [[action]] tables")
        self.actions = []
        for k, a in enumerate(raw, 1):
            t = Table(path, f"[[action]] #{k}: ", a)
            kind = t.choice("type", tuple(types))
            t.where = f"[[action]] #{k} ({kind}): "
            t.only(types[kind].keys)
            self.actions.append(types[kind](k, t, fleet))
        obstacles = [a for a in self.actions if isinstance(a, Obstacle)]
        for i, a in enumerate(obstacles):
            for b in obstacles[i + 1:]:
                if a.id == b.id and a.at_s <= b.until_s and b.at_s <= a.until_s:
                    raise BadInput(f"{path}: [[action]] #{b.num} (obstacle): id: obstacle {b.id} is "
                                   f"already played by action #{a.num} in an overlapping window")
        cuts = sorted((a for a in self.actions if isinstance(a, LinkCut)), key=lambda a: a.at_s)
        for i, a in enumerate(cuts):
            for b in cuts[i + 1:]:
                if a.uav == b.uav and b.at_s <= a.at_s + a.duration_s:
                    raise BadInput(f"{path}: [[action]] #{b.num} (link_cut): at_s: uav {b.uav}'s link is "
                                   f"still cut by action #{a.num} then (nothing reaches it)")
