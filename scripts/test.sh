#!/usr/bin/env bash
# The test suite: every crate's unit, integration and doc tests, each criterion benchmark
# run once as a test (the numerical tests use the optimised test profile), and the rerun
# recording test.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --all-targets
cargo test --workspace --doc
# The rerun recorder (feature `rerun` of dmpc-cli): builds the rerun SDK once and checks a
# recorded trial by decoding the .rrd file (no viewer or pip package needed).
cargo test -p dmpc-cli --features rerun --test recording
