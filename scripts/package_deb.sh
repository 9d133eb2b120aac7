#!/usr/bin/env bash
# Builds the Debian package of Aviary from binaries already built by cargo: aviary and
# sitl_mock (stripped) in /usr/bin, the systemd unit aviary-uav@.service, the README and the
# example fleet file in /usr/share/doc/aviary, /etc/aviary for the fleet file, and a system user
# `aviary` (in dialout, for the autopilot's serial port). Only dpkg-deb is needed (no cargo-deb).
#
#   scripts/package_deb.sh [--profile release|debug] [--target TRIPLE] [--out DIR]
#
# Defaults: --profile release, the host's target, --out target/deb. With --target
# aarch64-unknown-linux-gnu it packages target/aarch64-unknown-linux-gnu/PROFILE/ as arm64
# (build those with `cargo build --release --target aarch64-unknown-linux-gnu --workspace`).
# Prints the path of the .deb. Exit 2 on bad arguments or missing binaries.
set -euo pipefail
cd "$(dirname "$0")/.."

profile=release
target=""
out=target/deb
while [ $# -gt 0 ]; do
    case "$1" in
        --profile) profile="${2:?--profile needs release or debug}"; shift 2 ;;
        --target) target="${2:?--target needs a triple}"; shift 2 ;;
        --out) out="${2:?--out needs a directory}"; shift 2 ;;
        -h|--help) sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "package_deb.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done
case "$profile" in release|debug) ;; *) echo "package_deb.sh: --profile must be release or debug" >&2; exit 2 ;; esac

bindir="target/${target:+$target/}$profile"
for b in aviary sitl_mock; do
    if [ ! -x "$bindir/$b" ]; then
        echo "package_deb.sh: $bindir/$b not built (cargo build ${target:+--target $target }${profile/debug/}${profile/release/--release} --workspace)" >&2
        exit 2
    fi
done
case "${target:-host}" in
    host) arch=$(dpkg --print-architecture); strip=strip ;;
    aarch64-unknown-linux-gnu) arch=arm64; strip=aarch64-linux-gnu-strip ;;
    x86_64-unknown-linux-gnu) arch=amd64; strip=strip ;;
    armv7-unknown-linux-gnueabihf) arch=armhf; strip=arm-linux-gnueabihf-strip ;;
    *) echo "package_deb.sh: no Debian architecture known for $target" >&2; exit 2 ;;
esac
version=$(sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -1)
# The newest glibc symbol the binaries use is the libc6 they need (2.35 when built on Debian 12:
# Raspberry Pi OS bookworm and Ubuntu 22.04 have it, Debian 11 does not).
objdump="${strip%strip}objdump"
command -v "$objdump" >/dev/null || objdump=objdump
glibc=$(for b in aviary sitl_mock; do "$objdump" -T "$bindir/$b"; done 2>/dev/null \
    | grep -o 'GLIBC_[0-9.]*' | sed 's/GLIBC_//' | sort -uV | tail -1)
glibc=${glibc:-2.31}

root=$(mktemp -d)
chmod 0755 "$root"
trap 'rm -rf "$root"' EXIT
install -d "$root/DEBIAN" "$root/usr/bin" "$root/lib/systemd/system" \
    "$root/usr/share/doc/aviary/examples" "$root/etc/aviary"
for b in aviary sitl_mock; do
    if command -v "$strip" >/dev/null; then
        "$strip" -o "$root/usr/bin/$b" "$bindir/$b"
    else
        echo "package_deb.sh: $strip not found, packaging $b unstripped" >&2
        cp "$bindir/$b" "$root/usr/bin/$b"
    fi
    chmod 0755 "$root/usr/bin/$b"
done
install -m 0644 deploy/aviary-uav@.service "$root/lib/systemd/system/"
install -m 0644 README.md "$root/usr/share/doc/aviary/README.md"
install -m 0644 sitl_mock/README.md "$root/usr/share/doc/aviary/README.sitl_mock.md"
install -m 0644 config/fleet-example.toml "$root/usr/share/doc/aviary/examples/"
printf 'Aviary %s\nLicense: MIT OR Apache-2.0\n' "$version" > "$root/usr/share/doc/aviary/copyright"

cat > "$root/DEBIAN/control" <<CONTROL
Package: aviary
Version: $version
Architecture: $arch
Maintainer: Aviary developers <aviary@localhost>
Section: misc
Priority: optional
Depends: libc6 (>= $glibc), adduser
Suggests: mavlink-router
Description: MAVLink companion-computer controller for multi-UAV formation flight
 aviary uav (the daemon next to PX4 or ArduPilot, systemd unit aviary-uav@ID),
 aviary coordinator, aviary preflight (is the vehicle set up for the fleet?),
 aviary sim / sitl, and sitl_mock, a mock PX4 / ArduPilot for software in the loop.
CONTROL
cat > "$root/DEBIAN/postinst" <<'POSTINST'
#!/bin/sh
set -e
if [ "$1" = configure ]; then
    if ! getent passwd aviary >/dev/null; then
        adduser --system --group --no-create-home --home /nonexistent aviary
    fi
    getent group dialout >/dev/null && adduser aviary dialout >/dev/null || true
    if [ -d /run/systemd/system ]; then systemctl daemon-reload || true; fi
fi
POSTINST
# Removing the package stops the daemons (each leaves its vehicle holding or landing);
# an upgrade does not touch running ones (they keep the old binary until restarted).
cat > "$root/DEBIAN/prerm" <<'PRERM'
#!/bin/sh
set -e
if [ "$1" = remove ] && [ -d /run/systemd/system ]; then
    systemctl stop 'aviary-uav@*.service' || true
fi
PRERM
cat > "$root/DEBIAN/postrm" <<'POSTRM'
#!/bin/sh
set -e
if [ -d /run/systemd/system ]; then systemctl daemon-reload || true; fi
POSTRM
chmod 0755 "$root/DEBIAN/postinst" "$root/DEBIAN/prerm" "$root/DEBIAN/postrm"

mkdir -p "$out"
deb="$out/aviary_${version}_${arch}.deb"
# gzip: quick to build and to unpack on a Raspberry Pi; xz saves little on stripped binaries.
dpkg-deb --root-owner-group -Zgzip --build "$root" "$deb" >/dev/null
echo "$deb"
