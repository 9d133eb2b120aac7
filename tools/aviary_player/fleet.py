"""The fleet file, read for only what the player needs (the stack validates the rest): the
signing key, the operator's system id, the timeouts, each UAV's daemon and autopilot addresses."""
from .errors import BadInput
from .tables import REQUIRED, Table, load_toml


def parse_host_port(text):
    """'HOST:PORT' or '[V6]:PORT' -> (host, port), or None."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        return None
    return host.strip("[]"), int(port)


class FleetUav:
    def __init__(self, uid, link, link_addr, swarm_addr):
        self.id, self.link, self.link_addr, self.swarm_addr = uid, link, link_addr, swarm_addr


class Fleet:
    def __init__(self, path, link_overrides):
        data = load_toml(path, "fleet file")
        top = Table(path, "", data)
        fl = Table(path, "fleet.", top.get("fleet"))
        key_hex = fl.get("signing_key_hex", None)
        self.signing_key = None
        if key_hex is not None:
            try:
                self.signing_key = bytes.fromhex(key_hex)
            except (TypeError, ValueError):
                self.signing_key = None
            if self.signing_key is None or len(self.signing_key) != 32:
                fl.fail("signing_key_hex", "must be 64 hex digits (a 32-byte MAVLink 2 signing key)")
        # As the stack: a fleet with a key signs its autopilot links unless told not to.
        self.sign_autopilot_links = fl.boolean("sign_autopilot_links", True)
        sw = Table(path, "swarm.", top.get("swarm"))
        self.operator_system_id = sw.integer("operator_system_id", 255, 1, 255)
        to = Table(path, "timeouts.", top.get("timeouts", {}))
        self.goal_stale_s = to.number("goal_stale_s", 1.0, 0.0, lo_open=True)
        self.goal_hold_after_s = to.number("goal_hold_after_s", 5.0, 0.0, lo_open=True)
        uavs = top.get("uav")
        if not isinstance(uavs, list) or not uavs:
            top.fail("uav", "must be a non-empty array of [[uav]] tables")
        self.uavs = {}
        for k, u in enumerate(uavs, 1):
            t = Table(path, f"[[uav]] #{k}: ", u)
            uid = t.integer("id", REQUIRED, 1, 254)
            t.where = f"[[uav]] id = {uid}: "
            if uid in self.uavs:
                t.fail("id", "duplicate UAV id")
            link = t.string("link")
            swarm = parse_host_port(t.string("swarm_addr"))
            if swarm is None:
                t.fail("swarm_addr", "must be HOST:PORT")
            if uid in link_overrides:
                link_addr = link_overrides.pop(uid)
            else:
                scheme, _, rest = link.partition(":")
                link_addr = parse_host_port(rest) if scheme in ("udpout", "udp") else None
                if link_addr is None:
                    t.fail("link", f"{link!r}: the player reaches an autopilot only at a UDP address "
                                   "(udpout:HOST:PORT); give it with --link "
                                   f"{uid}=HOST:PORT")
            self.uavs[uid] = FleetUav(uid, link, link_addr, swarm)
        if link_overrides:
            raise BadInput(f"--link: no UAV {sorted(link_overrides)[0]} in {path}")

