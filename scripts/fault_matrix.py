#!/usr/bin/env python3
"""Fly scenarios through `aviary sitl` with autopilot-link faults and print one table row per
flight (markdown): the fault matrix of the README.

    cargo build --release --workspace
    python3 scripts/fault_matrix.py                      # cases 2 and 3: the whole matrix
    python3 scripts/fault_matrix.py --cases config/case2.toml --latency-ms 200 --drop 0.3 --no-swarm-rows

The matrix: autopilot latency 0/50/100/200 ms x loss 0/30 %, then swarm latency 200 ms with 50 ms
jitter and 30 % loss, clock skew +-2 s, and all of them together (with 200 ms / 30 % on the
autopilot links).

Each flight writes into OUT/<case>-lat<ms>-drop<p>/ (summary.json, trajectory.csv, logs/); the
table is printed and also written to OUT/matrix.md. Exit code 1 when any row failed its checks, 2 for bad input.
Standard library only.
"""
import argparse
import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path


def vehicle_limits(traj_csv: Path, after_s: float):
    """Largest horizontal and vertical speed in the ground truth after `after_s`."""
    vh = vz = 0.0
    with open(traj_csv) as f:
        header = f.readline().strip().split(",")
        col = {k: i for i, k in enumerate(header)}
        for line in f:
            c = line.split(",")
            if float(c[col["t"]]) < after_s:
                continue
            vh = max(vh, math.hypot(float(c[col["vx"]]), float(c[col["vy"]])))
            vz = max(vz, abs(float(c[col["vz"]])))
    return vh, vz


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=["config/case2.toml", "config/case3.toml"],
                    help="scenario files (default: cases 2 and 3)")
    ap.add_argument("--latency-ms", nargs="+", type=float, default=[0, 50, 100, 200],
                    help="autopilot-link latencies, each way, simulated ms")
    ap.add_argument("--drop", nargs="+", type=float, default=[0.0, 0.3],
                    help="autopilot-link loss probabilities, each way")
    ap.add_argument("--no-swarm-rows", action="store_true", help="only the autopilot-link grid")
    ap.add_argument("--time-scale", type=float, default=5.0, help="aviary sitl --time-scale (5)")
    ap.add_argument("--out", default="out/fault_matrix", help="one folder per flight, and matrix.md")
    ap.add_argument("--aviary", default=os.environ.get("AVIARY_BIN", "target/release/aviary"),
                    help="the aviary binary (default: $AVIARY_BIN or target/release/aviary)")
    a = ap.parse_args()
    if not os.access(a.aviary, os.X_OK):
        print(f"fault_matrix: {a.aviary}: no such executable (cargo build --release --workspace, "
              "or --aviary PATH)", file=sys.stderr)
        return 2
    missing = [c for c in a.cases if not Path(c).is_file()]
    if missing:
        print(f"fault_matrix: no such scenario file: {', '.join(missing)}", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [
        "| case | latency | loss | min pair | obstacle clearance | building clearance "
        "| final RMS | max speed hor / vert | result |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    failed = 0
    flights = []
    for case in a.cases:
        for lat, drop in itertools.product(a.latency_ms, a.drop):
            flights.append((case, f"{lat:g} ms", f"{drop:.0%}", f"lat{lat:g}-drop{drop:g}",
                            ["--autopilot-latency-ms", str(lat), "--autopilot-drop", str(drop)]))
        if not a.no_swarm_rows:
            swarm = ["--swarm-latency-ms", "200", "--swarm-jitter-ms", "50", "--swarm-drop", "0.3"]
            flights.append((case, "swarm 200+-50 ms", "swarm 30%", "swarm", swarm))
            flights.append((case, "clock skew +-2 s", "-", "skew", ["--clock-skew-s", "2"]))
            flights.append((case, "all: 200 ms + swarm + skew", "30% + swarm 30%", "all",
                            ["--autopilot-latency-ms", "200", "--autopilot-drop", "0.3",
                             *swarm, "--clock-skew-s", "2"]))
    for case, lat_s, drop_s, tag, extra in flights:
        name = f"{Path(case).stem}-{tag}"
        d = out / name
        cmd = [a.aviary, "sitl", case, "--out", str(d), "--time-scale", str(a.time_scale),
               *extra, "--no-plots"]
        print("$", " ".join(cmd), file=sys.stderr, flush=True)
        r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        print(r.stdout.strip().splitlines()[0] if r.stdout.strip() else "(no output)", file=sys.stderr)
        try:
            s = json.loads((d / "summary.json").read_text())
        except (OSError, ValueError):
            rows.append(f"| {Path(case).stem} | {lat_s} | {drop_s} | - | - | - | - | - | no summary (exit {r.returncode}) |")
            failed += 1
            continue
        vh, vz = vehicle_limits(d / "trajectory.csv", s.get("mission_start_s", 0.0))
        fmt = lambda v: "-" if v is None else f"{v:.3f} m"
        ok = bool(s["passed"])
        failed += not ok
        rows.append(
            f"| {Path(case).stem} | {lat_s} | {drop_s} | {fmt(s['min_pair_distance_m'])} "
            f"| {fmt(s['min_obstacle_clearance_m'])} | {fmt(s['min_building_clearance_m'])} "
            f"| {fmt(s['final_formation_rms_m'])} | {vh:.2f} / {vz:.2f} m/s "
            f"| {'passed' if ok else 'FAILED: ' + '; '.join(s.get('failures', []))} |"
        )
    table = "\n".join(rows)
    print(table)
    (out / "matrix.md").write_text(table + "\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
