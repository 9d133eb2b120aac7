#!/usr/bin/env bash
# Flies config/scale249.toml (249 UAVs through the street with a ball, time scale 1, multicast,
# the daemons in 2 hosts) while stalling its daemon hosts on purpose: from STALL_FROM_S on, one
# host is stopped (SIGSTOP) for STOP_S, then resumed (SIGCONT), every EVERY_S + STOP_S seconds,
# the two hosts in turn, STALLS times. Every daemon of a stopped host misses its deadlines and
# holds; the other host's daemons see its states late. Prints each flight's verdict line
# (min pair, obstacle and building clearance, final RMS) and its overload count.
#
# Usage: scripts/bench_stall.sh [RUNS]         (default: 1)
#   env: PROFILE=release (default; dev for debug binaries), OUT=/tmp/aviary-bench-stall,
#        STOP_S=0.5, EVERY_S=7, STALL_FROM_S=35, STALLS=13, SCENARIO=config/scale249.toml,
#        LOOP_HZ=50 (the daemons' control and telemetry rate, aviary sitl's --control-hz and
#        --telemetry-hz)
# A flight takes about 2.5 min of wall time; with less than ~2 idle cores the machine's own
# stalls add to the ones made here.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" = -h ] || [ "${1:-}" = --help ]; then sed -n '2,/^[^#]/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0; fi
: "${CARGO_TARGET_DIR:=target}"
PROFILE="${PROFILE:-release}"
RUNS="${1:-1}"
STOP_S="${STOP_S:-0.5}"; EVERY_S="${EVERY_S:-7}"; STALL_FROM_S="${STALL_FROM_S:-35}"
STALLS="${STALLS:-13}"; SCENARIO="${SCENARIO:-config/scale249.toml}"
[ -r "$SCENARIO" ] || { echo "bench_stall.sh: $SCENARIO: no such scenario file" >&2; exit 2; }
cargo build --workspace --bins --profile "$PROFILE" -q
dir="$CARGO_TARGET_DIR/$([ "$PROFILE" = dev ] && echo debug || echo "$PROFILE")"
export SITL_MOCK_BIN="$dir/sitl_mock" RUST_LOG=info NO_COLOR=1
out_root="${OUT:-/tmp/aviary-bench-stall}"
mkdir -p "$out_root"
for run in $(seq 1 "$RUNS"); do
  out="$out_root/run$run"; rm -rf "$out"
  "$dir/aviary" sitl "$SCENARIO" --time-scale 1 --swarm-transport multicast --uav-processes 2 \
    --no-plots --control-hz "${LOOP_HZ:-50}" --telemetry-hz "${LOOP_HZ:-50}" \
    --out "$out" >"$out.stdout" 2>"$out.stderr" &
  pid=$!
  sleep "$STALL_FROM_S"
  k=0
  while kill -0 "$pid" 2>/dev/null && [ "$k" -lt "$STALLS" ]; do
    # The hosts are the two `aviary uav --id A-B` processes, lowest ids first.
    host=$(pgrep -f -- "aviary uav .*--id " | while read -r p; do
      printf '%s %s\n' "$(tr '\0' ' ' </proc/"$p"/cmdline | grep -o -- '--id [0-9]*' | cut -d' ' -f2)" "$p"
    done | sort -n | awk -v k="$((k % 2))" 'NR == k + 1 {print $2}')
    if [ -n "$host" ]; then kill -STOP "$host"; sleep "$STOP_S"; kill -CONT "$host"; fi
    k=$((k + 1))
    sleep "$EVERY_S"
  done
  rc=0; wait "$pid" || rc=$?
  if [ "$rc" -ge 2 ]; then
    echo "bench_stall.sh: aviary sitl exited $rc:" >&2; tail -3 "$out.stderr" >&2; exit "$rc"
  fi
  echo "run $run: $(grep -E 'sitl \(' "$out.stdout" | head -1)"
  overloads=$(cat "$out"/logs/uav-*.log | grep -c "overloaded: the loop" || true)
  echo "run $run: $overloads overload entries; $(grep -E 'real time|REAL TIME' "$out.stdout" | head -1 | cut -c1-120)"
done
