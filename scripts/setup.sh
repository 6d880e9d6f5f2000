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
# The independent peers of the ROS 2 interoperability tests, pinned, in .venv at the
# repository's root (the tests look there, or in $DMPC_PYTHON): eclipse-zenoh (zenoh's
# own Python binding, for rmw_zenoh's keys, attachments and liveliness tokens), rosbags
# (an independent ROS 2 CDR serialiser and RIHS01 type hashes) and cyclonedds (an
# independent DDS implementation).
root="$(cd "$(dirname "$0")/.." && pwd)"
if ! command -v python3 >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq python3 python3-venv; \
  else echo "setup.sh: python3 is needed for the ROS 2 interoperability tests" >&2; exit 1; fi
fi
if [ ! -x "$root/.venv/bin/python" ]; then
  python3 -m venv "$root/.venv" || { echo "setup.sh: python3 -m venv failed (apt-get install python3-venv)" >&2; exit 1; }
fi
"$root/.venv/bin/python" -m pip install -q --disable-pip-version-check \
  -r "$root/scripts/requirements-test.txt"
"$root/.venv/bin/python" -c "import zenoh, rosbags, cyclonedds; from importlib.metadata import version as v; print('python test peers:', *(f'{p} {v(p)}' for p in ('eclipse-zenoh', 'rosbags', 'cyclonedds')))"
