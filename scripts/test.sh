#!/usr/bin/env bash
# The test suite: every crate's unit, integration and doc tests, and each criterion
# benchmark run once as a test (the numerical tests use the optimised test profile).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --all-targets
cargo test --workspace --doc
