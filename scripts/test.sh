#!/usr/bin/env bash
# The test suite: every crate's unit, integration and doc tests, and each criterion
# benchmark run once as a test (the numerical tests use the optimised test profile),
# built once with every optional part switched on, so nothing is compiled twice:
#   dmpc-hw/firmware-tests  the pad firmware in the loop (built with avr-gcc, run in
#                           simavr: a few seconds; scripts/setup.sh installs them);
#   dmpc-hw/crazyflie       the real Crazyflie link (built and unit-tested, never flown:
#                           it needs a radio);
#   dmpc-cli/rerun          the rerun recorder (the SDK; a test decodes a recorded .rrd);
#   dmpc/zenoh              the inter-process goal link (sessions on loopback) and ROS 2
#                           over rmw_zenoh (against Python peers scripts/setup.sh installs);
#   dmpc-cli/dds            ROS 2 over DDS (RustDDS, against the cyclonedds Python binding).
# Then a type check of the default build, the one `cargo run -p dmpc-cli` makes.
set -euo pipefail
cd "$(dirname "$0")/.."
# What the tests need, installed if missing (idempotent: a few seconds once installed).
bash scripts/setup.sh
features="dmpc-hw/firmware-tests,dmpc-hw/crazyflie,dmpc-cli/rerun,dmpc/zenoh,dmpc-cli/zenoh,dmpc-cli/dds"
cargo test --workspace --all-targets --features "$features"
cargo test --workspace --doc --features "$features"
cargo check --workspace --all-targets
