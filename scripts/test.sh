#!/usr/bin/env bash
# The test suite: every crate's unit, integration and doc tests, and each criterion
# benchmark run once as a test (the numerical tests use the optimised test profile), then
# the pad firmware in the loop (built with avr-gcc, run in simavr: a few seconds), a build
# of the real Crazyflie link (feature `crazyflie`, never run: it needs a radio), and the
# rerun recording test.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --all-targets
cargo test --workspace --doc
cargo test -p dmpc-hw --features firmware-tests --test firmware_in_the_loop
cargo check -p dmpc-hw --features crazyflie
# The rerun recorder (feature `rerun` of dmpc-cli): builds the rerun SDK once and checks a
# recorded trial by decoding the .rrd file (no viewer or pip package needed).
cargo test -p dmpc-cli --features rerun --test recording
