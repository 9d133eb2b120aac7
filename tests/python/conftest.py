"""Fixtures for the sitl_mock tests: start the built binary on free UDP ports, kill it afterwards.

The binary is $SITL_MOCK_BIN, default target/debug/sitl_mock under the repository root
(build it first with `cargo build --workspace`).
"""
import os
import random
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported anywhere

REPO_ROOT = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 15.0


def aviary_bin() -> Path:
    """$AVIARY_BIN, default target/debug/aviary under the repository root."""
    p = Path(os.environ.get("AVIARY_BIN", REPO_ROOT / "target" / "debug" / "aviary"))
    if not p.is_file():
        pytest.fail(f"aviary binary not found at {p}: run `cargo build --workspace` or set AVIARY_BIN")
    return p


def sitl_mock_bin() -> Path:
    p = Path(os.environ.get("SITL_MOCK_BIN", REPO_ROOT / "target" / "debug" / "sitl_mock"))
    if not p.is_file():
        pytest.fail(f"sitl_mock binary not found at {p}: run `cargo build --workspace` or set SITL_MOCK_BIN")
    return p


def free_udp_base(n: int) -> int:
    """A base port such that base..base+n-1 are all free for UDP on 127.0.0.1."""
    for _ in range(200):
        base = random.randint(20000, 60000 - n)
        socks = []
        try:
            for i in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + i))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free UDP port range")


class SitlMock:
    """A running sitl_mock process."""

    def __init__(self, vehicles: int, autopilot: str, extra: list[str]):
        self.vehicles = vehicles
        self.base_port = free_udp_base(vehicles)
        self.cmd = [
            str(sitl_mock_bin()),
            "--vehicles", str(vehicles),
            "--autopilot", autopilot,
            "--base-port", str(self.base_port),
            *extra,
        ]
        self.proc = subprocess.Popen(
            self.cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={**os.environ, "RUST_LOG": os.environ.get("RUST_LOG", "info")},
        )
        self.stdout_lines: list[str] = []
        self.stderr_lines: list[str] = []
        self._ready = threading.Event()
        threading.Thread(target=self._pump, args=(self.proc.stdout, self.stdout_lines, True), daemon=True).start()
        threading.Thread(target=self._pump, args=(self.proc.stderr, self.stderr_lines, False), daemon=True).start()
        if not self._ready.wait(START_TIMEOUT_S):
            self.stop()
            raise RuntimeError(f"sitl_mock did not get ready: {self.cmd}\n{''.join(self.stderr_lines)}")

    def _pump(self, stream, sink, watch_ready):
        for line in stream:
            sink.append(line)
            if watch_ready and line.strip() == "ready":
                self._ready.set()

    def port(self, vehicle_id: int) -> int:
        return self.base_port + vehicle_id - 1

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        return self.proc.returncode


@pytest.fixture
def sitl():
    """Factory: sitl(vehicles, autopilot, *extra_args) -> SitlMock; every process is stopped after the test."""
    started: list[SitlMock] = []

    def start(vehicles: int = 1, autopilot: str = "px4", *extra: str) -> SitlMock:
        s = SitlMock(vehicles, autopilot, list(extra))
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


def deadline(seconds: float) -> float:
    return time.monotonic() + seconds
