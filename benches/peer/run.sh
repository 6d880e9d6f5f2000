#!/usr/bin/env bash
# The side-by-side comparison of SPEC 12, in one run: IPOPT (CasADi, exact Hessian, MUMPS,
# tol 1e-8) on every instance of benches/peer/instances, then our solver, converged and RTI,
# on the same files from the same initial guesses; prints the table of benches/README.md.
#   bash benches/peer/run.sh [--repeat N] [extra `dmpc-cli peer` flags, e.g. --hessian exact]
set -euo pipefail
cd "$(dirname "$0")/../.."
B=${DMPC_CLI:-target/release/dmpc-cli}
[ -x "$B" ] || cargo build --release -p dmpc-cli
REPEAT=20
if [ "${1:-}" = "--repeat" ]; then REPEAT=$2; shift 2; fi
OUT=${PEER_OUT:-$(mktemp -d)}
mkdir -p "$OUT"
python3 benches/peer/ipopt_peer.py benches/peer/instances -o "$OUT/ipopt.json" --repeat "$REPEAT" >/dev/null
"$B" peer benches/peer/instances --ipopt "$OUT/ipopt.json" --repeat "$REPEAT" --json "$OUT/ours.json" "$@"
echo "(IPOPT's results: $OUT/ipopt.json, ours: $OUT/ours.json)"
