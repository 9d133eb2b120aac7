#!/usr/bin/env bash
# Measures the largest fleet `aviary sitl` flies in real time (time scale 1, or TIME_SCALE) on
# this machine.
#
# For each N it writes a short planar scenario (no buildings, hovering formation, barrier area
# ~9 m^2 per UAV), runs `aviary sitl` and reads the logs:
#   - every daemon's "control loop timing" line (achieved control rate, late ticks > 1.5 periods),
#   - sitl_mock's final stats (frames received per vehicle per second, late wake-ups),
#   - the flight's PASSED/FAILED checks.
# "Real time" = flight PASSED, no daemon overloaded (summary.json's kept_real_time) and every
# daemon's real-time factor (its loop's achieved rate over LOOP_HZ x TIME_SCALE, wall) >= 0.95. Late ticks (> 1.5 periods apart) are shown beside it. Stops at the first N
# that fails (see OUT/nN.stdout for the failed check). Launch spacing: SPACING_M (default 1.5 m, as the cases).
#
# Usage: scripts/bench_fleet.sh [N ...]        (default: 8 16 32 64 96)
#   env: PROFILE=release to build and run release binaries (default: dev), DURATION_S=20,
#        TIME_SCALE=K (default 1), LOOP_HZ=HZ (the daemons' control and telemetry rate, default 50), TRANSPORT=unicast|multicast|broadcast (default unicast), UAV_PROCESSES=auto|P (default
#        auto: one process per daemon up to 16 UAVs, one host per core beyond).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" = -h ] || [ "${1:-}" = --help ]; then sed -n '2,/^[^#]/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0; fi
for n in ${@:-}; do
  case "$n" in
    ''|*[!0-9]*) echo "bench_fleet.sh: $n: not a fleet size (a whole number of UAVs, 1-249); see --help" >&2; exit 2 ;;
  esac
  if [ "$n" -lt 1 ] || [ "$n" -gt 249 ]; then
    echo "bench_fleet.sh: $n: a fleet size is 1-249 UAVs (one MAVLink network)" >&2; exit 2
  fi
done
: "${CARGO_TARGET_DIR:=target}"
PROFILE="${PROFILE:-dev}"
DURATION_S="${DURATION_S:-20}"
cargo build --workspace --bins --profile "$PROFILE" -q
dir="$CARGO_TARGET_DIR/$([ "$PROFILE" = dev ] && echo debug || echo "$PROFILE")"
AVIARY="$dir/aviary"
export SITL_MOCK_BIN="${SITL_MOCK_BIN:-$dir/sitl_mock}" RUST_LOG=info NO_COLOR=1
out_root="${OUT:-/tmp/aviary-bench-fleet}"
mkdir -p "$out_root"
printf '%5s %8s %6s %9s %12s %12s %10s %14s %10s %s\n' N result rtf overloads min_ctrl_hz max_late_% max_gap_ms mock_rx/veh/s mock_ovr verdict
for n in "${@:-8 16 32 64 96}"; do
  for n in $n; do
  a=$(python3 -c "import math;print(round(math.sqrt(4.5*$n),2))")
  scn="$out_root/fleet$n.toml"
  cat >"$scn" <<TOML
# Fleet capacity benchmark: $n UAVs, planar hovering formation, no buildings.
duration_s = $DURATION_S
dt_s = 0.1
seed = 1
[swarm]
n_uavs = $n
launch_center = [0.0, 0.0, 0.0]
launch_spacing_m = ${SPACING_M:-1.5}
[barrier]
center = [0.0, 0.0, 5.0]
size = [$a, $(python3 -c "print(2*$a)"), 0.0]
velocity = [0.0, 0.0, 0.0]
start_s = 5.0
[checks]
formation_rms_max_m = 1.0
require_past_buildings = false
TOML
  out="$out_root/n$n"; rm -rf "$out"
  if "$AVIARY" sitl "$scn" --out "$out" --time-scale "${TIME_SCALE:-1}" --no-plots \
      --swarm-transport "${TRANSPORT:-unicast}" --uav-processes "${UAV_PROCESSES:-auto}" \
      --control-hz "${LOOP_HZ:-50}" --telemetry-hz "${LOOP_HZ:-50}" >"$out.stdout" 2>"$out.stderr"; then res=PASSED; else res=FAILED; fi
  stats=$(cat "$out"/logs/uav-*.log | grep "control loop timing" || true)
  min_hz=$(grep -o 'rate_hz=[0-9.]*' <<<"$stats" | cut -d= -f2 | sort -g | head -1)
  max_late=$(grep -o 'ticks=[0-9]* late=[0-9]*' <<<"$stats" | awk -F'[= ]' '{p=100*$4/$2; if(p>m)m=p} END{printf "%.2f", m}')
  max_gap=$(grep -o 'max_gap_ms=[0-9.]*' <<<"$stats" | cut -d= -f2 | sort -g | tail -1)
  nstats=$(grep -c "control loop timing" <<<"$stats" || true)
  # sitl_mock's final line: total stats; frames received / vehicles / its lifetime.
  mock="$out/logs/sitl_mock.log"
  rx=$(grep -o 'rx_frames: [0-9]*' "$mock" | tail -1 | awk '{print $2}')
  ovr=$(grep -o 'tick_overruns: [0-9]*' "$mock" | tail -1 | awk '{print $2}')
  t0=$(head -1 "$mock" | awk '{print $1}'); t1=$(grep stopped "$mock" | tail -1 | awk '{print $1}')
  life=$(python3 -c "from datetime import datetime as d;f=lambda s:d.fromisoformat(s.rstrip('Z'));print((f('$t1')-f('$t0')).total_seconds())" 2>/dev/null || echo 0)
  rxps=$(python3 -c "print(f'{${rx:-0}/$n/max($life,1e-9):.1f}')")
  read -r rtf overloads kept < <(python3 -c "
import json
try:
    t = json.load(open('$out/summary.json'))['timing']
    print(f\"{t['real_time_factor']:.3f} {t['overloads']} {t['kept_real_time']}\")
except Exception:
    print('? ? False')")
  ok=$(python3 -c "print('yes' if '$res'=='PASSED' and $nstats==$n and '$kept'=='True' and '$rtf' != '?' and float('$rtf') >= 0.95 else 'NO')")
  printf '%5s %8s %6s %9s %12s %12s %10s %14s %10s %s\n' "$n" "$res" "$rtf" "$overloads" "${min_hz:-?}" "$max_late" "${max_gap:-?}" "$rxps" "${ovr:-?}" "$ok"
  [ "$ok" = yes ] || exit 0
  done
done
