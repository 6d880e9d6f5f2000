#!/usr/bin/env bash
# Installs the system packages dmpc needs on a fresh Debian machine. The default build
# (solver, gp, dmpc, cli) needs only a Rust toolchain and a C compiler; the pad firmware
# and its firmware-in-the-loop tests (hw/firmware) need make, avr-gcc, avr-libc and
# libsimavr-dev. Idempotent: it installs only what is missing.
set -euo pipefail
if ! command -v cargo >/dev/null 2>&1; then
  echo "setup.sh: cargo not found; install a Rust toolchain (rustup) first" >&2
  exit 1
fi
if ! command -v cc >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq build-essential; \
  else echo "setup.sh: a C compiler is needed (apt-get install build-essential)" >&2; exit 1; fi
fi
need=()
command -v make >/dev/null 2>&1 || need+=(make)
command -v avr-gcc >/dev/null 2>&1 || need+=(gcc-avr)
[ -f /usr/lib/avr/include/avr/io.h ] || need+=(avr-libc)
[ -f /usr/include/simavr/sim_avr.h ] || need+=(libsimavr-dev)
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq "${need[@]}"; \
  else echo "setup.sh: the pad firmware needs: apt-get install ${need[*]}" >&2; exit 1; fi
fi
cargo --version
avr-gcc --version | head -n 1
