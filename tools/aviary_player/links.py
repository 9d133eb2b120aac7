"""The player's links to the stack: connected UDP sockets as pymavlink files, MAVLink 2 signing,
a daemon's swarm address, an autopilot reached as a GCS (its telemetry, acks, params), and the
vehicles' simulated clock synced from their telemetry."""
import socket
import time

from .errors import BadInput
from .mav import CLOCK_MSGS, COMP_GCS, mavlink

# The vehicles' clock rate is checked against --time-scale over this long before any action.
RATE_CHECK_WALL_S = 1.0


class Datagrams:
    """A connected UDP socket as the `file` of a pymavlink MAVLink object."""

    def __init__(self, addr):
        host, port = addr
        try:
            info = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
        except socket.gaierror as e:
            raise BadInput(f"cannot resolve {host}:{port}: {e}") from None
        self.sock = socket.socket(info[0], socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sock.connect(info[4])
        self.addr = f"{host}:{port}"
        self.refused = 0

    def write(self, buf):
        try:
            self.sock.send(buf)
        except (ConnectionRefusedError, BlockingIOError, OSError):
            self.refused += 1

    def recv_all(self):
        """Every datagram waiting, each with the wall time it was read."""
        out = []
        while True:
            try:
                out.append((self.sock.recv(65536), time.monotonic()))
            except BlockingIOError:
                return out
            except ConnectionRefusedError:
                self.refused += 1
            except OSError:
                return out


def signing_now():
    """The MAVLink signing clock now: 10 us units since 2015-01-01 UTC."""
    return int((max(time.time(), 1420070400) - 1420070400) * 100_000)


class _SignedNow(mavlink.MAVLink):
    """pymavlink's encoder with its signing timestamp moved up to the wall clock before every
    frame: pymavlink only counts it up one unit a frame, so a player that waits before its first
    frame to a daemon would stamp it seconds behind, and a new stream more than 2 s behind the
    receiver's clock is refused as a replay (mavframe's signing window)."""

    def send(self, mavmsg, force_mavlink1=False):
        if self.signing.sign_outgoing:
            self.signing.timestamp = max(self.signing.timestamp, signing_now())
        super().send(mavmsg, force_mavlink1=force_mavlink1)


def new_mav(dgrams, sysid, key):
    mav = _SignedNow(dgrams, srcSystem=sysid, srcComponent=COMP_GCS)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.link_id = 0
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = signing_now()
    return mav


class Daemon:
    """One daemon's swarm address."""

    def __init__(self, uav, sysid, key):
        self.uav = uav
        self.dg = Datagrams(uav.swarm_addr)
        self.mav = new_mav(self.dg, sysid, key)
        self.warned_refused = 0
        self.next_warn = 0.0

    def send(self, f):
        f(self.mav)


class Vehicle:
    """One autopilot, reached as a GCS."""

    def __init__(self, uav, sysid, key):
        self.uav = uav
        self.id = uav.id
        self.dg = Datagrams(uav.link_addr)
        self.mav = new_mav(self.dg, sysid, key)
        self.heard_wall = None
        self.last_tb = None  # latest telemetry time, simulated s
        self.rel_alt = None
        self.acks = []
        self.params = {}
        self.texts = []
        self.watch = None  # a LinkCut waiting for the telemetry gap
        self.max_gap_since_watch = 0.0
        self.silent_until_sim = None

    def texts_hint(self):
        return f" (last STATUSTEXT: {self.texts[-1]!r})" if self.texts else ""

    def on_message(self, p, m, wall):
        if m.get_type() == "BAD_DATA" or m.get_srcSystem() != self.id:
            return
        self.heard_wall = wall
        t = m.get_type()
        if t in CLOCK_MSGS:
            tb = m.time_boot_ms / 1000.0
            p.clock.observe(tb, wall)
            if self.last_tb is not None and tb > self.last_tb:
                gap = tb - self.last_tb
                if self.watch is not None:
                    self.max_gap_since_watch = max(self.max_gap_since_watch, gap)
                    if gap > 0.5 * self.watch.duration_s:
                        self.watch.restored(p, self.last_tb, tb)
            if self.last_tb is None or tb > self.last_tb:
                self.last_tb = tb
            if t == "GLOBAL_POSITION_INT":
                self.rel_alt = m.relative_alt / 1000.0
                p.on_altitude(self, tb)
        elif t == "COMMAND_ACK":
            self.acks.append((m.command, m.result))
        elif t == "PARAM_VALUE":
            pid = m.param_id.decode(errors="replace") if isinstance(m.param_id, bytes) else m.param_id
            self.params[pid] = m.param_value
        elif t == "STATUSTEXT":
            self.texts.append(m.text)


class SimClock:
    """The vehicles' simulated clock from their telemetry: sim = offset + scale * wall, the offset
    taken from the least delayed message seen (the largest time_boot_ms - scale * wall)."""

    def __init__(self, scale):
        self.scale = scale
        self.offset = None
        self.first = None
        self.rate_checked = False

    def observe(self, tb, wall):
        off = tb - self.scale * wall
        if self.offset is None or off > self.offset:
            self.offset = off
        if self.first is None:
            self.first = (wall, tb)
        elif not self.rate_checked and wall - self.first[0] >= RATE_CHECK_WALL_S:
            rate = (tb - self.first[1]) / (wall - self.first[0])
            self.rate_checked = True
            if not 0.8 <= rate / self.scale <= 1.25:
                raise BadInput(f"--time-scale {self.scale:g}: the vehicles' clock runs x{rate:.2f} "
                               "faster than the wall clock; give the stack's --time-scale")

    def now(self, wall):
        return None if self.offset is None else self.offset + self.scale * wall

