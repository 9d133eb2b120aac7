"""The fleet file: read and checked just enough to be rewritten, rewritten onto the replayer's
sockets, its signing key, and written back as TOML.
"""
import json
import math
import re
import tomllib

from . import BadInput


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def toml_key(k):
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def toml_dump(d, prefix=""):
    """A TOML document for a tomllib-parsed dict (tables and arrays of tables as sections)."""
    def is_table_array(v):
        return isinstance(v, list) and v and all(isinstance(x, dict) for x in v)
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in d.items()
             if not isinstance(v, dict) and not is_table_array(v)]
    for k, v in d.items():
        if isinstance(v, dict):
            lines += ["", f"[{prefix}{toml_key(k)}]", toml_dump(v, f"{prefix}{toml_key(k)}.")]
    for k, v in d.items():
        if is_table_array(v):
            for item in v:
                lines += ["", f"[[{prefix}{toml_key(k)}]]", toml_dump(item, f"{prefix}{toml_key(k)}.")]
    return "\n".join(lines).strip("\n") + ("\n" if not prefix else "")


def replay_fleet(fleet, uav_id, ap_port, daemon_swarm_port, peer_ports, coord_port):
    """The fleet dict with UAV uav_id's links on the replayer's sockets."""
    fleet = json.loads(json.dumps(fleet))  # deep copy (plain TOML data)
    fleet["swarm"]["coordinator_addr"] = f"127.0.0.1:{coord_port}"
    # The replayer stands in for every other sender on a socket of its own: a recording flown
    # on a multicast or broadcast group is replayed over unicast, so every frame comes from it.
    if fleet["swarm"].get("transport", "unicast") != "unicast":
        fleet["swarm"]["transport"] = "unicast"
        fleet["swarm"].pop("group_addr", None)
    for u in fleet["uav"]:
        if u["id"] == uav_id:
            u["link"] = f"udpout:127.0.0.1:{ap_port}"
            u["swarm_addr"] = f"127.0.0.1:{daemon_swarm_port}"
        else:
            u["swarm_addr"] = f"127.0.0.1:{peer_ports[u['id']]}"
    return fleet


def parse_key(hexkey):
    if hexkey is None:
        return None
    try:
        key = bytes.fromhex(hexkey.strip())
    except ValueError:
        key = b""
    if len(key) != 32:
        raise BadInput("fleet.signing_key_hex: must be 64 hex digits")
    return key


def load_fleet(path, uav_id):
    """A fleet file as plain TOML data, checked just enough to be rewritten for the replay (the
    daemon validates the rest and names what is wrong)."""
    if not path.is_file():
        raise BadInput(f"{path}: no such file")
    try:
        fleet = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise BadInput(f"{path}: not TOML: {e}") from e
    try:
        ids = [u["id"] for u in fleet["uav"]]
        fleet["swarm"]["coordinator_addr"]
        fleet["barrier"]["center"][2]
        fleet["fleet"]
    except (KeyError, TypeError, IndexError) as e:
        raise BadInput(f"{path}: not a fleet file (missing {e})") from e
    if uav_id not in ids:
        raise BadInput(f"{path}: no [[uav]] with id {uav_id}")
    return fleet
