#!/usr/bin/env bash
# The side-by-side comparison of MODEL.md §12, in one run: IPOPT (CasADi, exact
# Hessian, MUMPS, tol 1e-8) on every instance of benches/peer/instances (both agents,
# N = 20 and 50) and benches/peer/standard (the hanging chain, the pendulum on a cart), then
# our solver, converged and RTI, on the same files from the same initial guesses; prints
# the tables of benches/README.md.
#   bash benches/peer/run.sh [--repeat N] [extra `dmpc-cli peer` flags, e.g. --hessian exact]
set -euo pipefail
cd "$(dirname "$0")/../.."
B=${DMPC_CLI:-target/release/dmpc-cli}
[ -x "$B" ] || cargo build --release -p dmpc-cli
PY=${PEER_PYTHON:-python3}
REPEAT=20
if [ "${1:-}" = "--repeat" ]; then REPEAT=$2; shift 2; fi
OUT=${PEER_OUT:-$(mktemp -d)}
mkdir -p "$OUT"
DIRS=(benches/peer/instances benches/peer/standard)
"$PY" benches/peer/ipopt_peer.py "${DIRS[@]}" -o "$OUT/ipopt.json" --repeat "$REPEAT" >/dev/null
"$B" peer "${DIRS[@]}" --ipopt "$OUT/ipopt.json" --repeat "$REPEAT" --json "$OUT/ours.json" "$@"
echo "(IPOPT's results: $OUT/ipopt.json, ours: $OUT/ours.json)"
