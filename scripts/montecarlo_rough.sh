#!/usr/bin/env bash
# 1,000 seeded Monte-Carlo runs of cases 1-4 in rough conditions (not in CI: about 25 minutes on
# two cores): 5 cm position noise, a 0.1 s actuator lag, 100 ms each way on the autopilot link,
# neighbours' states 100 ms old, gusts of 0.2 m/s^2 per axis (2 s correlation) independent per
# UAV. Each case writes DIR/caseN/montecarlo.json; the worst figures are printed.
# Usage: scripts/montecarlo_rough.sh [OUT_DIR] (default out/montecarlo_rough); RUNS=N to change
# the number of runs.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/montecarlo_rough}"
runs="${RUNS:-1000}"
cargo build --release --locked --bin aviary
mkdir -p "$out"
for c in 1 2 3 4; do
  # aviary exits 1 when a run fails a check: the verdict below is on separation and contact.
  ./target/release/aviary sim "config/case$c.toml" --runs "$runs" --out "$out/case$c" \
    --position-sigma-m 0.05 --actuator-tau-s 0.1 --autopilot-latency-ms 100 \
    --swarm-latency-ms 100 --gust-mps2 0.2 --gust-tau-s 2 > "$out/case$c.txt" || true
  head -n 2 "$out/case$c.txt"
done
# The criterion here is separation and contact; runs that fail only on the final RMS are
# counted apart.
python3 - "$out" <<'PY'
import json, sys, pathlib
bad = 0
for c in range(1, 5):
    mc = json.loads((pathlib.Path(sys.argv[1]) / f"case{c}" / "montecarlo.json").read_text())
    rs = mc["results"]
    unsafe = [r["seed"] for r in rs if any(not f.startswith("final formation RMS") for f in r["failures"])]
    rms_only = sum(1 for r in rs if r["failures"] and r["seed"] not in unsafe)
    print(f"case{c}: {len(rs)} runs, worst pair {mc['worst_min_pair_distance_m']:.3f} m, "
          f"worst obstacle {mc['worst_min_obstacle_clearance_m']}, worst building "
          f"{mc['worst_min_building_clearance_m']:.3f} m, worst final RMS {mc['worst_final_formation_rms_m']:.3f} m; "
          f"{rms_only} runs over the RMS check only; other failures: {unsafe[:10]}")
    bad += len(unsafe)
sys.exit(1 if bad else 0)
PY
