#!/usr/bin/env bash
# Round trips between two network-namespace hosts on this machine (tests/src/netlab/): through
# our bridge (iceoryx2 -> bridge -> Zenoh -> bridge -> iceoryx2 and back) against raw Zenoh
# pub/sub of the same bytes between the same two hosts, on a direct link and through the
# harness's delay relay. Needs root and iproute2. Prints a Markdown table (README, "Between
# hosts"); extra arguments go to `host-peer bench` (--runs R --count N --delays-ms 0,1,5).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -p swarm-e2e --bin host-peer
exec target/release/host-peer bench "$@"
