#!/usr/bin/env bash
# The benchmarks behind README "Benchmarks": the Rust criterion benches (control step, Lloyd
# iteration, distributed vs centralised formation, whole flights) and their NumPy/SciPy
# baselines at the same sizes, so the ratios can be checked. Makes its own venv (.venv-bench)
# with numpy and scipy from PyPI.
# Usage: scripts/bench.sh [--no-sim]   (--no-sim skips the whole-flight bench, ~2 minutes)
set -euo pipefail
cd "$(dirname "$0")/.."

uptime
cargo bench --bench control
cargo bench --bench lloyd -- "lloyd/"
# Prints the CVT energies of centralised and distributed formations first.
cargo bench --bench distributed
if [[ "${1:-}" != "--no-sim" ]]; then
    cargo bench --bench sim
fi

python3 -m venv .venv-bench
.venv-bench/bin/pip install --quiet --disable-pip-version-check numpy scipy
.venv-bench/bin/python benches/baseline/run.py
uptime
