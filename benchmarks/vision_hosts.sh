#!/usr/bin/env bash
# Bytes between hosts per round of a `vision` run over three network-namespace hosts
# (tests/src/netlab/): the feature packets (keypoints and descriptors) the launch's bridges
# relayed, against the raw 921,600-byte frames they replace. Needs root and iproute2. Uses the
# debug `swarm` and `agent` binaries (bytes do not depend on the build). Prints a Markdown
# table; extra arguments go to `host-peer vision-bytes` (--runs R --rounds N --followers F
# --seed S).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --locked -p orchestrator --bin swarm
cargo build --locked -p agent --bin agent
cargo build --locked -p swarm-e2e --bin host-peer
exec target/debug/host-peer vision-bytes "$@"
