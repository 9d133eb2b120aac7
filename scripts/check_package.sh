#!/usr/bin/env bash
# Checks the Debian package from the installed files only: builds it (scripts/package_deb.sh),
# unpacks it into a throwaway root (dpkg -x), verifies the systemd unit there
# (systemd-analyze verify --root: ExecStart must exist and run in that root), runs the
# installed `aviary --help`, then starts the installed sitl_mock (signed, with the parameters
# the README has users set) and runs the installed `aviary preflight --all --json` against it:
# it must say OK for the vehicle. Prints what it checked; exit 0 when all passed.
#
#   scripts/check_package.sh [--profile debug|release]     (default debug: what CI has built)
set -euo pipefail
cd "$(dirname "$0")/.."
profile=debug
if [ "${1:-}" = --profile ]; then profile="${2:?}"; fi
for tool in dpkg-deb dpkg systemd-analyze python3; do
    command -v "$tool" >/dev/null || { echo "check_package.sh: $tool is needed" >&2; exit 2; }
done

work=$(mktemp -d)
mock_pid=""
cleanup() {
    if [ -n "$mock_pid" ]; then kill "$mock_pid" 2>/dev/null || true; wait "$mock_pid" 2>/dev/null || true; fi
    rm -rf "$work"
}
trap cleanup EXIT

deb=$(scripts/package_deb.sh --profile "$profile" --out "$work/deb")
echo "built $deb ($(du -h "$deb" | cut -f1))"
root="$work/root"
dpkg -x "$deb" "$root"
echo "unpacked into $root: $(cd "$root" && find . -type f | sort | tr '\n' ' ')"

# The unit's default dependencies (sysinit.target, ...) come from the host's systemd.
cp -a /lib/systemd/system/*.target "$root/lib/systemd/system/"
verify=$(systemd-analyze verify --root="$root" aviary-uav@1.service 2>&1) || {
    echo "systemd-analyze verify failed: $verify" >&2; exit 1; }
if [ -n "$verify" ]; then echo "systemd-analyze verify complained: $verify" >&2; exit 1; fi
echo "systemd-analyze verify --root aviary-uav@1.service: clean"

"$root/usr/bin/aviary" --help | grep -q preflight
"$root/usr/bin/aviary" preflight --help | grep -q -- --all
echo "installed aviary --help and preflight --help: ok"

key=$(python3 -c 'import secrets; print(secrets.token_hex(32))')
# The values README "Companion computer" tells users to set (aviary::preflight::recommended_params).
"$root/usr/bin/sitl_mock" --vehicles 1 --autopilot px4 --base-port 0 --signing-key "$key" \
    --param COM_OF_LOSS_T=1 --param COM_OBL_RC_ACT=5 --param COM_RCL_EXCEPT=4 \
    > "$work/mock.out" 2> "$work/mock.err" &
mock_pid=$!
addr=""
for _ in $(seq 1 100); do
    addr=$(sed -n 's/^vehicle 1 udp //p' "$work/mock.out")
    if [ -n "$addr" ] && grep -q '^ready' "$work/mock.out"; then break; fi
    kill -0 "$mock_pid" 2>/dev/null || { echo "sitl_mock died: $(cat "$work/mock.err")" >&2; exit 1; }
    sleep 0.1
done
[ -n "$addr" ] || { echo "sitl_mock did not get ready" >&2; exit 1; }
cat > "$work/fleet.toml" <<FLEET
[fleet]
origin_lat_deg = 47.397742
origin_lon_deg = 8.545594
origin_alt_m = 488.0
signing_key_hex = "$key"
sign_autopilot_links = true
[swarm]
coordinator_addr = "127.0.0.1:15999"
[barrier]
center = [0.0, 0.0, 4.0]
size = [6.0, 12.0, 0.0]
[[uav]]
id = 1
link = "udpout:$addr"
swarm_addr = "127.0.0.1:0"
FLEET
set +e
"$root/usr/bin/aviary" preflight --config "$work/fleet.toml" --all --json > "$work/preflight.json"
rc=$?
set -e
status=$(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(d["status"], len(d["uavs"]), d["uavs"][0]["status"])' "$work/preflight.json")
if [ "$rc" != 0 ] || [ "$status" != "OK 1 OK" ]; then
    echo "installed aviary preflight: exit $rc, status $status" >&2
    cat "$work/preflight.json" >&2
    exit 1
fi
echo "installed aviary preflight --all against the installed sitl_mock: exit 0, $status"
