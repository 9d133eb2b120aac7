"""The live replay: the replayer's sockets, the daemon process on the replay fleet file, the
schedule of recorded frames on the new daemon's clock, live COMMAND_ACKs, and re-signing.
"""
import gc
import heapq
import os
import select
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field

from . import BadInput
from .fleet import parse_key, replay_fleet, toml_dump
from .recording import COMP_ONBOARD, command_key, new_codec, setpoint_of

SIGNING_EPOCH_S = 1420070400


def udp_socket():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


class Signer:
    """Re-encodes frames as their sender, signed with fresh timestamps (one stream per sender)."""

    def __init__(self, key):
        self.key = key
        self.codecs = {}
        self.decoder = new_codec()

    def encode(self, frame):
        if self.key is None:
            return frame.raw
        mav = self.codecs.get(frame.src)
        if mav is None:
            mav = new_codec(*frame.src)
            mav.signing.secret_key = self.key
            mav.signing.link_id = 0
            mav.signing.sign_outgoing = True
            self.codecs[frame.src] = mav
        now = int((time.time() - SIGNING_EPOCH_S) * 1e5)
        mav.signing.timestamp = max(mav.signing.timestamp, now)
        mav.seq = frame.msg.get_seq()
        return frame.msg.pack(mav)


@dataclass
class ReplayResult:
    setpoints: list = field(default_factory=list)        # Setpoint (daemon clock)
    setpoint_wall: list = field(default_factory=list)    # (wall s, daemon clock s)
    states: list = field(default_factory=list)           # (daemon clock s, msg), after the run
    state_wall: list = field(default_factory=list)       # (wall s, msg) as received
    commands: list = field(default_factory=list)         # dicts
    lateness_s: list = field(default_factory=list)       # send lateness, wall s
    frames_sent: int = 0
    undecodable: int = 0
    exit_code: object = None
    anchor_wall: float = 0.0
    anchor_first: object = None  # the anchor taken from the daemon's first frame
    died: str = ""


def run_replay(rec, fleet, args, work):
    """Starts the daemon on a replay fleet file and plays the recording to it."""
    k = args.time_scale or rec.time_scale
    key = parse_key(fleet["fleet"].get("signing_key_hex"))
    swarm_signer = Signer(key)
    # As the stack: a fleet with a key signs its autopilot links unless told not to.
    ap_signer = Signer(key if fleet["fleet"].get("sign_autopilot_links", True) else None)

    ap = udp_socket()
    coord = udp_socket()
    peers = {u["id"]: udp_socket() for u in fleet["uav"] if u["id"] != rec.uav}
    # The daemon binds port 0 for its swarm socket (no race for a free port with other
    # processes); its first swarm frame (a heartbeat at start-up) tells where it is.
    daemon_swarm = None
    coord_id = fleet["swarm"].get("coordinator_system_id", 250)
    replay_path = work / "replay-fleet.toml"
    replay_path.write_text(toml_dump(replay_fleet(
        fleet, rec.uav, ap.getsockname()[1], 0,
        {i: s.getsockname()[1] for i, s in peers.items()}, coord.getsockname()[1])))

    def swarm_socket_of(src):
        return peers.get(src[0], coord) if src[0] != coord_id else coord

    # The blind schedule: (daemon clock s, order, socket, encoder, frame). ACKs are answered live.
    schedule = [(f.tau_s, i, ap, ap_signer, f) for i, f in enumerate(rec.autopilot) if f.type != "COMMAND_ACK"]
    schedule += [(f.tau_s, len(rec.frames) + i, swarm_socket_of(f.src), swarm_signer, f)
                 for i, f in enumerate(rec.swarm)]
    schedule.sort(key=lambda e: (e[0], e[1]))
    first_daemon_tau = rec.daemon[0].tau_s
    answers = {kk: list(v) for kk, v in rec.answers.items()}

    log = open(work / f"uav-{rec.uav}.log", "w")
    cmd = [str(args.aviary_bin), "uav", "--config", str(replay_path), "--id", str(rec.uav),
           "--time-scale", repr(k), "--tlog", str(work / f"uav-{rec.uav}.tlog")]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log,
                            env={**os.environ, "RUST_LOG": os.environ.get("RUST_LOG", "info")})
    res = ReplayResult()
    parsers = {}
    daemon_ap_addr = None
    pending = []  # heap of (wall due, order, socket, encoder, frame) for live answers
    order = 0
    idx = 0
    socks = [ap, coord, *peers.values()]
    start_deadline = time.monotonic() + args.start_timeout_s
    end_wall = None
    stop_sent = False

    def handle(sock, data, addr, now):
        nonlocal daemon_ap_addr, daemon_swarm, order
        p = parsers.setdefault(sock.fileno(), new_codec())
        try:
            msgs = p.parse_buffer(bytearray(data)) or []
        except Exception:  # noqa: BLE001
            res.undecodable += 1
            return
        for m in msgs:
            if m.get_type() == "BAD_DATA" or (m.get_srcSystem(), m.get_srcComponent()) != (rec.uav, COMP_ONBOARD):
                continue
            t = m.get_type()
            if sock is ap:
                daemon_ap_addr = addr
                if t == "SET_POSITION_TARGET_LOCAL_NED":
                    res.setpoints.append(setpoint_of(m))
                    res.setpoint_wall.append((now, m.time_boot_ms / 1000.0))
                    # The setpoints carry the daemon's clock: re-anchor the schedule on the
                    # earliest arrival (lower envelope), as the recording's clock was measured.
                    est = now - m.time_boot_ms / 1000.0 / k
                    if res.anchor_first is None:
                        res.anchor_first = res.anchor_wall
                        res.anchor_wall = est
                    else:
                        res.anchor_wall = min(res.anchor_wall, est)
                elif t in ("COMMAND_LONG", "COMMAND_INT"):
                    kk = command_key(m)
                    queue = answers.get(kk)
                    recorded = queue.pop(0) if queue else None
                    res.commands.append({"command": m.command, "params": list(kk[2]),
                                         "recorded": recorded is not None,
                                         "answers": len(recorded) if recorded else 0})
                    for delay, f in recorded or []:
                        order += 1
                        heapq.heappush(pending, (now + delay / k, order, ap, ap_signer, f))
            else:
                daemon_swarm = daemon_swarm or addr
                if t == "LOCAL_POSITION_NED" and sock is coord:
                    # The daemon sends each state to every peer: keep the coordinator's copy. Its
                    # time_boot_ms is the mission clock: timed by arrival instead.
                    res.state_wall.append((now, m))

    # No collector pauses while frames are due every few ms (the recording is already in memory).
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        while True:
            now = time.monotonic()
            if (daemon_ap_addr is None or daemon_swarm is None) and now > start_deadline:
                raise BadInput(f"the daemon sent nothing on its autopilot or swarm link within "
                               f"{args.start_timeout_s} s (see {work / f'uav-{rec.uav}.log'})")
            # Send what is due, once both of the daemon's sockets are known.
            if daemon_ap_addr is not None and daemon_swarm is not None:
                while idx < len(schedule):
                    due = res.anchor_wall + schedule[idx][0] / k
                    if due > now:
                        break
                    _, _, sock, enc, f = schedule[idx]
                    to = daemon_ap_addr if sock is ap else daemon_swarm
                    try:
                        sock.sendto(enc.encode(f), to)
                    except OSError:
                        pass  # the daemon's socket is not up (yet, or any more): UDP is lossy
                    res.lateness_s.append(now - due)
                    res.frames_sent += 1
                    idx += 1
                while pending and pending[0][0] <= now:
                    _, _, sock, enc, f = heapq.heappop(pending)
                    sock.sendto(enc.encode(f), daemon_ap_addr)
                    res.frames_sent += 1
            if idx >= len(schedule) and not pending and daemon_swarm is not None and not stop_sent:
                proc.send_signal(signal.SIGTERM)
                stop_sent = True
                end_wall = now + args.stop_timeout_s
            code = proc.poll()
            if code is not None:
                res.exit_code = code
                if not stop_sent:
                    res.died = f"the daemon exited with {code} during the replay"
                break
            if end_wall is not None and now > end_wall:
                proc.kill()
                res.exit_code = proc.wait()
                res.died = "the daemon did not stop on SIGTERM"
                break
            # Wait for input or the next due frame.
            nxt = [0.05]
            if daemon_ap_addr is not None and daemon_swarm is not None and idx < len(schedule):
                nxt.append(res.anchor_wall + schedule[idx][0] / k - now)
            if pending:
                nxt.append(pending[0][0] - now)
            ready, _, _ = select.select(socks, [], [], max(0.0, min(nxt)))
            for s in ready:
                while True:
                    try:
                        data, addr = s.recvfrom(65536)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    # Stamped after it was read: never earlier than its arrival (the clock
                    # anchor is a lower envelope, so late stamps are harmless, early ones not).
                    now = time.monotonic()
                    first = daemon_ap_addr is None and s is ap
                    handle(s, data, addr, now)
                    if first and daemon_ap_addr is not None:
                        # The daemon's clock started just before its first frame: anchor here.
                        res.anchor_wall = now - first_daemon_tau / k
    finally:
        gc.enable()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if res.exit_code is None:
            res.exit_code = proc.returncode
        log.close()
        for s in socks:
            s.close()
    res.time_scale = k
    res.states = [((w - res.anchor_wall) * k, m) for w, m in res.state_wall]
    res.tlog = work / f"uav-{rec.uav}.tlog"
    return res
