#!/usr/bin/env bash
# Regenerates benches/peer/instances/: OCP instance files (MODEL.md §10) of both agents captured
# from simulated trials, approach and descent, oracle and GP maps. Then run
#   python3 benches/peer/ipopt_peer.py benches/peer/instances -o benches/peer/ipopt-results.json
# to refresh IPOPT's results (the fixtures of tests/tests/instance.rs).
set -euo pipefail
cd "$(dirname "$0")/../.."
B=${DMPC_CLI:-target/release/dmpc-cli}
[ -x "$B" ] || cargo build --release -p dmpc-cli
OUT=benches/peer/instances
rm -rf "$OUT"
mkdir -p "$OUT"
ex() { "$B" export-ocp -o "$OUT" $CFG "$@" >/dev/null; }
# Every capture twice: with the model's default horizons (N = 20) and from trials whose agents plan
# N = 50 stages (benches/peer/n50.toml; files prefixed n50-).
for CFG in "" "--config benches/peer/n50.toml --prefix n50-"; do
# proposed (oracle map), default start (1, 1): landing allowed at 3.04 s, touchdown 4.11 s
ex --agent multirotor --strategy proposed --at 0.5 --at 2.0 --at 3.2 --at 3.6 --at 3.9
ex --agent platform --strategy proposed --at 0 --at 0.5 --at 1.5 --at 3.0 --at 3.5
# gp-mean (GP trained on the Experiment 3 data), start (0.5, 0.5): landing at 2.22 s
ex --agent multirotor --strategy gp-mean --platform-start 0.5 0.5 --at 0.5 --at 1.5 --at 2.4 --at 2.8
ex --agent platform --strategy gp-mean --platform-start 0.5 0.5 --at 0.5 --at 1.5 --at 2.5
# gp-mean-var (mean and variance terms), start (0.5, -0.5): landing at 1.12 s
ex --agent multirotor --strategy gp-mean-var --platform-start 0.5 -0.5 --at 0.4 --at 1.3 --at 1.6
ex --agent platform --strategy gp-mean-var --platform-start 0.5 -0.5 --at 0.3 --at 1.0 --at 1.5
# uav-tilt in calm waves and cooperative (no map on the platform)
ex --agent multirotor --strategy uav-tilt --wave calm --platform-start -1 0 --at 1.0
ex --agent platform --strategy cooperative --at 0.5
done
ls "$OUT" | wc -l
