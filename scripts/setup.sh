#!/usr/bin/env bash
# Installs the system packages dmpc needs on a fresh Debian machine. The default build
# (solver, gp, dmpc, cli) needs only a Rust toolchain and a C compiler; optional features
# add their own lines here.
set -euo pipefail
if ! command -v cargo >/dev/null 2>&1; then
  echo "setup.sh: cargo not found; install a Rust toolchain (rustup) first" >&2
  exit 1
fi
if ! command -v cc >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq build-essential; \
  else echo "setup.sh: a C compiler is needed (apt-get install build-essential)" >&2; exit 1; fi
fi
cargo --version
