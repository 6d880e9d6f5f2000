#!/usr/bin/env bash
# The test suite: every crate's unit, integration and doc tests, and each criterion
# benchmark run once as a test (the numerical tests use the optimised test profile), then
# the pad firmware in the loop (built with avr-gcc, run in simavr: a few seconds), and a
# build of the real Crazyflie link (feature `crazyflie`, never run: it needs a radio).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --all-targets
cargo test --workspace --doc
cargo test -p dmpc-hw --features firmware-tests --test firmware_in_the_loop
cargo check -p dmpc-hw --features crazyflie
