"""An attacker on the machine of a running `aviary sitl` stack, for tests/python/test_attacks.py.

One process, plain UDP sockets on 127.0.0.1 and pymavlink's encoders: no key, no privileges. It
watches the vehicles as a GCS would (sitl_mock answers every client) for the clock and the UAVs'
positions, finds the daemons' autopilot sockets in /proc/net/udp, and plays bounded attacks.
Every loop is bounded in count and in time; nothing is sent anywhere but 127.0.0.1.
"""
import math
import os
import random
import signal
import socket
import struct
import subprocess
import time
import tomllib

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

LOCALHOST = "127.0.0.1"
COMP_AUTOPILOT = 1
COMP_GCS = 190
COMP_ONBOARD = 191
GOAL_TYPE_MASK = 0x0DC0
PX4_POSCTL = 3 << 16  # PX4 main mode POSCTL: not OFFBOARD
WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3


def host_port(text):
    host, port = text.rsplit(":", 1)
    return host, int(port)


class Fleet:
    """What an attacker reads from DIR/fleet.toml (written by `aviary sitl`)."""

    def __init__(self, path):
        doc = tomllib.loads(open(path).read())
        f = doc["fleet"]
        self.origin = (f["origin_lat_deg"], f["origin_lon_deg"], f["origin_alt_m"])
        self.signed = "signing_key_hex" in f
        self.coordinator_addr = host_port(doc["swarm"]["coordinator_addr"])
        self.uavs = {}
        for u in doc["uav"]:
            assert u["link"].startswith("udpout:"), u["link"]
            self.uavs[u["id"]] = {"link": host_port(u["link"][len("udpout:"):]),
                                  "swarm": host_port(u["swarm_addr"])}

    def enu(self, lat_deg, lon_deg, rel_alt_m):
        """Fleet ENU of a fix (local tangent plane at the origin; cm-exact over the flight)."""
        lat0 = math.radians(self.origin[0])
        s = math.sin(lat0)
        n = WGS84_A / math.sqrt(1 - WGS84_E2 * s * s)
        m = n * (1 - WGS84_E2) / (1 - WGS84_E2 * s * s)
        return (math.radians(lon_deg - self.origin[1]) * n * math.cos(lat0),
                math.radians(lat_deg - self.origin[0]) * m, rel_alt_m)


def proc_net_udp():
    """[(local (ip, port), remote (ip, port))] of every IPv4 UDP socket on the machine."""
    def addr(hexaddr):
        ip, port = hexaddr.split(":")
        return socket.inet_ntoa(int(ip, 16).to_bytes(4, "little")), int(port, 16)
    rows = []
    with open("/proc/net/udp") as f:
        next(f)
        for line in f:
            cols = line.split()
            rows.append((addr(cols[1]), addr(cols[2])))
    return rows


def connected_to(port):
    """Local addresses of the UDP sockets connect()ed to 127.0.0.1:port: a daemon's autopilot
    link, seen as any user on the machine sees it."""
    return [loc for loc, rem in proc_net_udp() if rem == (LOCALHOST, port)]


class Watcher:
    """The vehicles as a GCS sees them: sim time (time_boot_ms) and positions in the fleet frame."""

    def __init__(self, fleet):
        self.fleet = fleet
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOCALHOST, 0))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=254, srcComponent=COMP_GCS)
        self.parsers = {}
        self.pos = {}  # uav id -> (sim t, (x, y, z))
        self.mode = {}  # uav id -> custom_mode of its autopilot's last HEARTBEAT
        self.sim_offset = None  # sim = offset + wall (x scale), from the least delayed fix
        self.scale = None
        self.last_hb = 0.0

    def hello(self):
        hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                               0, 0, 0, 3).pack(self.mav)
        for u in self.fleet.uavs.values():
            self.sock.sendto(hb, u["link"])
        self.last_hb = time.monotonic()

    def poll(self):
        if time.monotonic() - self.last_hb > 0.5:
            self.hello()
        for _ in range(2000):
            try:
                buf, src = self.sock.recvfrom(65536)
            except (BlockingIOError, ConnectionRefusedError):
                return
            p = self.parsers.setdefault(src, mavlink.MAVLink(None))
            p.robust_parsing = True
            for m in p.parse_buffer(buf) or []:
                if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == COMP_AUTOPILOT:
                    self.mode[m.get_srcSystem()] = m.custom_mode
                if m.get_type() == "GLOBAL_POSITION_INT":
                    t = m.time_boot_ms / 1000.0
                    self.pos[m.get_srcSystem()] = (t, self.fleet.enu(m.lat / 1e7, m.lon / 1e7, m.relative_alt / 1000.0))
                    if self.scale is not None:
                        off = t - self.scale * time.monotonic()
                        self.sim_offset = off if self.sim_offset is None else max(self.sim_offset, off)

    def sim_now(self):
        return None if self.sim_offset is None else self.sim_offset + self.scale * time.monotonic()

    def wait(self, cond, timeout_s, what):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.poll()
            if cond():
                return
            time.sleep(0.005)
        raise TimeoutError(f"attacker: {what} not within {timeout_s} s")

    def close(self):
        self.sock.close()


def encoder(sysid, compid):
    return mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def ned(enu):
    return enu[1], enu[0], -enu[2]


def state_frame(sysid, enu, vel_enu, time_ms):
    n, e, d = ned(enu)
    vn, ve, vd = ned(vel_enu)
    return mavlink.MAVLink_local_position_ned_message(time_ms, n, e, d, vn, ve, vd).pack(encoder(sysid, COMP_ONBOARD))


def obstacle_frame(sysid, oid, enu, radius, time_ms):
    n, e, d = ned(enu)
    return mavlink.MAVLink_obstacle_distance_3d_message(
        time_ms, mavlink.MAV_DISTANCE_SENSOR_UNKNOWN, mavlink.MAV_FRAME_LOCAL_NED, oid,
        n, e, d, radius, radius).pack(encoder(sysid, COMP_GCS))


def goal_frame(sysid, target, enu, time_ms):
    n, e, d = ned(enu)
    return mavlink.MAVLink_set_position_target_local_ned_message(
        time_ms, target, COMP_ONBOARD, mavlink.MAV_FRAME_LOCAL_NED, GOAL_TYPE_MASK,
        n, e, d, 0, 0, 0, 0, 0, 0, 0, 0).pack(encoder(sysid, COMP_GCS if sysid != 250 else 190))


def forged_fix(mav, fleet, time_ms):
    """The vehicle on the ground at the fleet origin, at rest."""
    lat, lon, alt = fleet.origin
    return mavlink.MAVLink_global_position_int_message(
        time_ms, int(lat * 1e7), int(lon * 1e7), int(alt * 1000), 0, 0, 0, 0, 0).pack(mav)


def forged_set_mode(mav, target, px4_main_mode):
    """COMMAND_LONG DO_SET_MODE (custom mode) for vehicle `target`'s autopilot, as a ground
    station sends it."""
    return mav.command_long_encode(target, COMP_AUTOPILOT, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                   mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, px4_main_mode,
                                   0, 0, 0, 0, 0).pack(mav)


def forged_heartbeat(mav):
    """Disarmed, in POSCTL (not OFFBOARD), standing by."""
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_POSCTL, mavlink.MAV_STATE_STANDBY, 3).pack(mav)


def junk(rng):
    """A datagram of junk: random bytes, a run of 0xFD (every byte a MAVLink 2 start), or a
    header that promises more than the datagram holds."""
    k = rng.randrange(3)
    if k == 0:
        return rng.randbytes(rng.randrange(1, 300))
    if k == 1:
        return b"\xfd" * rng.randrange(1, 300)
    return b"\xfd" + bytes([255, 0, 0, rng.randrange(256), 1, 191]) + rng.randbytes(rng.randrange(0, 40))


def flood(targets, seconds, max_datagrams, seed=7):
    """Junk to every target, round robin, as fast as one socket goes, for `seconds` or
    `max_datagrams`, whichever comes first. Returns datagrams sent per target."""
    rng = random.Random(seed)
    pool = [junk(rng) for _ in range(512)]
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((LOCALHOST, 0))
    s.setblocking(False)
    sent = {t: 0 for t in targets}
    end = time.monotonic() + seconds
    i = 0
    try:
        while i < max_datagrams and (i % 256 or time.monotonic() < end):
            t = targets[i % len(targets)]
            try:
                s.sendto(pool[i % len(pool)], t)
                sent[t] += 1
            except (BlockingIOError, ConnectionRefusedError):
                pass
            i += 1
    finally:
        s.close()
    return sent


def spoof_socket():
    """A raw IPv4 socket that sends UDP datagrams with any source address (root only): how an
    attacker on the autopilot's network speaks with the autopilot's own address."""
    return socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW)


def send_spoofed(raw, src, dst, payload):
    """`payload` as a UDP datagram from `src` to `dst` ((ip, port) on 127.0.0.1 only). The
    kernel fills the IP checksum; a UDP checksum of 0 means none (allowed in IPv4)."""
    assert src[0] == LOCALHOST and dst[0] == LOCALHOST, (src, dst)
    ip = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 28 + len(payload), 0, 0x4000, 64,
                     socket.IPPROTO_UDP, 0, socket.inet_aton(src[0]), socket.inet_aton(dst[0]))
    udp = struct.pack("!HHHH", src[1], dst[1], 8 + len(payload), 0)
    raw.sendto(ip + udp + payload, (dst[0], 0))


def fix_at(mav, fleet, enu, vel_enu, time_ms):
    """GLOBAL_POSITION_INT of a vehicle at fleet ENU `enu` with velocity `vel_enu`."""
    lat0, lon0, alt0 = fleet.origin
    lat0r = math.radians(lat0)
    s = math.sin(lat0r)
    n = WGS84_A / math.sqrt(1 - WGS84_E2 * s * s)
    m = n * (1 - WGS84_E2) / (1 - WGS84_E2 * s * s)
    lat = lat0 + math.degrees(enu[1] / m)
    lon = lon0 + math.degrees(enu[0] / (n * math.cos(lat0r)))
    vn, ve, vd = ned(vel_enu)
    return mavlink.MAVLink_global_position_int_message(
        time_ms, int(lat * 1e7), int(lon * 1e7), int((alt0 + enu[2]) * 1000), int(enu[2] * 1000),
        int(vn * 100), int(ve * 100), int(vd * 100), 0).pack(mav)


def disarmed_heartbeat(mav):
    """A PX4 autopilot's HEARTBEAT: disarmed, in POSCTL."""
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_POSCTL, mavlink.MAV_STATE_STANDBY, 3).pack(mav)


def attacked_flight(aviary, scenario, out, scale, n, play, cwd):
    """Flies `aviary sitl SCENARIO --unsigned` into `out` and plays `play(fleet)` against it once
    its fleet.toml is written (every loop bounded). Returns (what play returned, the exit code,
    the fleet); an attack's own failure is raised after the stack has stopped."""
    console = open(out / "sitl_console.txt", "w")
    sitl = subprocess.Popen(
        [str(aviary), "sitl", str(scenario), "--out", str(out), "--time-scale", str(scale),
         "--unsigned", "--no-plots"],
        cwd=cwd, stdout=console, stderr=subprocess.STDOUT, text=True)
    rec, err = None, None
    try:
        end = time.monotonic() + 60
        while True:
            assert sitl.poll() is None, "aviary sitl exited early:\n" + (out / "sitl_console.txt").read_text()
            try:
                fleet = Fleet(out / "fleet.toml")
                if len(fleet.uavs) == n:
                    break
            except (FileNotFoundError, ValueError, KeyError):
                pass  # not written (completely) yet
            assert time.monotonic() < end, "no fleet.toml from aviary sitl in 60 s"
            time.sleep(0.05)
        assert not fleet.signed
        try:
            rec = play(fleet)
        except (AssertionError, TimeoutError) as e:
            err = e
        sitl.wait(timeout=120)
    finally:
        if sitl.poll() is None:
            sitl.send_signal(signal.SIGTERM)
            sitl.wait(timeout=30)
        console.close()
    if err is not None:
        raise err
    return rec, sitl.returncode, fleet
