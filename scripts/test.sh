#!/usr/bin/env bash
# Runs every test of Aviary on a fresh machine: the Rust workspace (unit, property, integration
# and the 100-run Monte-Carlo tests) and the Python/pymavlink tests (installs pymavlink itself).
set -euo pipefail
cd "$(dirname "$0")/.."

cargo build --workspace --all-targets --locked
cargo test --workspace --locked

python3 -m venv .venv
.venv/bin/pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
export SITL_MOCK_BIN="$PWD/target/debug/sitl_mock"
export AVIARY_BIN="$PWD/target/debug/aviary"
.venv/bin/python -m pytest -q tests/python
