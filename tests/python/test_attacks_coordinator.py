"""Attacks on a real `aviary coordinator` process by a fleet member (a compromised daemon, or, in
an unsigned fleet, anyone who can send from its address): a flood of STATUSTEXT frames whose text
carries a newline and terminal escapes.

What must hold: the coordinator logs a member's text escaped (no forged log line, no control
character in the log) and within a per-UAV budget (10 lines at once, then 2 a second); what is
over the budget is counted and summarised once a second as "N statustext lines suppressed from
uav X"; the coordinator keeps running.
"""
import os
import socket
import subprocess
import threading
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from conftest import aviary_bin, deadline, free_udp_base

FRAMES_PER_DATAGRAM = 1000
COUNTED = 100_000
# A newline, a carriage return and an ANSI "erase line" then a fake log line: 50 bytes at most.
FORGED = b"ok\nFORGED ERROR coordinator: hijacked\r\x1b[2Kfake"


def fleet_file(tmp_path: Path, base: int) -> Path:
    p = tmp_path / "fleet.toml"
    p.write_text(f"""
[fleet]
origin_lat_deg = 47.397742
origin_lon_deg = 8.545594
origin_alt_m = 488.0
[swarm]
coordinator_addr = "127.0.0.1:{base}"
[barrier]
center = [0.0, 0.0, 5.0]
size = [6.0, 12.0, 0.0]
[[uav]]
id = 1
link = "udpout:127.0.0.1:14540"
swarm_addr = "127.0.0.1:{base + 1}"
""")
    return p


class Coordinator:
    """`aviary coordinator` with its output (stdout and stderr) collected line by line."""

    def __init__(self, fleet: Path):
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            [str(aviary_bin()), "coordinator", "--config", str(fleet)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            env={**os.environ, "RUST_LOG": "info"},
        )
        self.bytes = 0
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self):
        # Bytes, split on b"\n" only: what a log file or journal would store as lines.
        for line in self.proc.stdout:
            self.bytes += len(line)
            self.lines.append(line.decode("utf-8", "replace"))

    def wait_for(self, text: str, timeout_s: float = 20.0) -> None:
        end = deadline(timeout_s)
        while time.monotonic() < end:
            if any(text in l for l in self.lines):
                return
            time.sleep(0.05)
        raise AssertionError(f"the coordinator never logged {text!r}:\n{''.join(self.lines[-50:])}")

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)


def suppressed(lines: list[str]) -> int:
    """The total the summary lines report."""
    n = 0
    for l in lines:
        if "statustext lines suppressed from uav 1" in l:
            n += int(l.split("statustext lines suppressed")[0].split()[-1])
    return n


def test_a_member_s_statustext_flood_is_escaped_rate_limited_and_summarised(tmp_path):
    base = free_udp_base(2)
    c = Coordinator(fleet_file(tmp_path, base))
    try:
        c.wait_for("coordinator up")
        before = len(c.lines)
        # UAV 1's daemon (its system id and component, from its configured address).
        mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", base + 1))
        frame = mav.statustext_encode(mavlink2.MAV_SEVERITY_WARNING, FORGED).pack(mav)
        # Datagrams of 1,000 frames each, 500 a second at most (a burst faster than the
        # coordinator reads only fills the kernel's buffer), until the coordinator has counted
        # COUNTED lines it held back.
        started = time.monotonic()
        end = deadline(60)
        datagrams = 0
        while suppressed(c.lines) < COUNTED:
            assert time.monotonic() < end, f"{suppressed(c.lines)} counted after {datagrams} datagrams"
            sock.sendto(frame * FRAMES_PER_DATAGRAM, ("127.0.0.1", base))
            datagrams += 1
            time.sleep(0.002)
        flood_s = time.monotonic() - started
        # Then one line now and then until it is logged (the budget refills at 2 a second):
        # every datagram of the flood was read before it, and what was held back is
        # summarised no later than with it.
        end = deadline(20)
        markers = 0
        while not any("end-of-flood" in l for l in c.lines[before:]):
            assert time.monotonic() < end, "the coordinator never logged a line after the flood"
            sock.sendto(mav.statustext_encode(mavlink2.MAV_SEVERITY_INFO, b"end-of-flood").pack(mav),
                        ("127.0.0.1", base))
            markers += 1
            time.sleep(0.25)
        c.wait_for("statustext lines suppressed from uav 1")
        lines = c.lines[before:]
        status = [l for l in lines if "UAV status" in l and "FORGED" in l]
        summaries = [l for l in lines if "statustext lines suppressed" in l]
        counted = suppressed(c.lines)
        print(f"sent {datagrams * FRAMES_PER_DATAGRAM} status lines in {flood_s:.2f} s: "
              f"{len(status)} logged, {counted} counted in {len(summaries)} summary lines; "
              f"{len(lines)} log lines, {c.bytes} bytes of output in all")
        print("".join(status[:1] + summaries[:1]))
        assert c.proc.poll() is None, "the coordinator keeps running"
        # Bounded: the burst, then 2 a second over the flood and the wait.
        elapsed = time.monotonic() - started
        assert 1 <= len(status) <= 10 + 2 * elapsed + 2, len(status)
        # ... and with them one summary a second, and the coordinator's own few lines.
        assert len(lines) <= 10 + 3 * elapsed + 20, f"{len(lines)} lines:\n{''.join(lines[-20:])}"
        assert COUNTED <= len(status) + counted <= datagrams * FRAMES_PER_DATAGRAM + markers
        # No forged line: the newline, the carriage return and the escape are written escaped,
        # in the one line of the status.
        for l in lines:
            if "FORGED" in l:
                assert "UAV status" in l, f"forged line: {l!r}"
                assert "ok\\nFORGED ERROR coordinator: hijacked\\r\\x1b[2Kfake" in l, l
            assert "\r" not in l and "\x1b" not in l, f"control character in the log: {l!r}"
    finally:
        c.stop()
