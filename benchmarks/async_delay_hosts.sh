#!/usr/bin/env bash
# benchmarks/async_delay.py with every launch over two network-namespace hosts on this machine
# (tests/src/netlab/): makes the hosts, starts `swarm host` on each and runs the script on the
# first with `--hosts-file` (the pairs that straddle the hosts gossip through the launch's
# relay). Needs root and iproute2. Extra arguments go to async_delay.py (not --jobs).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --locked -p orchestrator --bin swarm -p agent --bin agent -p swarm-e2e --bin scale-hosts
exec target/debug/scale-hosts serve --hosts 2 -- "$(command -v python3)" \
  "$PWD/benchmarks/async_delay.py" --bin "$PWD/target/debug" --hosts-file '{hosts}' --jobs 1 "$@"
