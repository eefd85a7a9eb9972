#!/usr/bin/env bash
# Rounds per second of one swarm (8 followers, exact perception) over two network-namespace
# hosts on this machine (tests/src/netlab/ and tests/src/swarm_host.rs: `swarm host` on each, `swarm launch --hosts` on
# host 0) with 0, 1 and 5 ms added to every link from the launch to a host, against the same
# swarm launched on one host in the same run; median of several runs, Markdown table. Needs
# root and iproute2. Extra arguments go to `host-peer rounds` (--runs R --rounds N
# --followers F --delays-ms 0,1,5 --bin-dir DIR). `swarm` and `agent` come from target/debug
# unless --bin-dir names another directory (e.g. target/release after
# `cargo build --release -p orchestrator --bin swarm -p agent`).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -p swarm-e2e --bin host-peer
cargo build --locked -p orchestrator --bin swarm -p agent --bin agent
exec target/release/host-peer rounds "$@"
