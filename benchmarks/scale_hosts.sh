#!/usr/bin/env bash
# An `async` swarm over network-namespace hosts on this machine (tests/src/netlab/): N
# followers over K hosts (`swarm host` on each, `swarm launch --hosts` on host 0) against a
# baseline on one host measured in the same run: start-up time, memory per agent process (RSS,
# PSS) and updates/s. Needs root and iproute2. Prints a Markdown table (README,
# "The `async` schedule across hosts"). Extra arguments go to `scale-hosts` (--n 1024 --hosts 4 --base-n 256
# --updates 400 --tick-hz 1 --runs 1). PROFILE=release builds and runs release binaries.
set -euo pipefail
cd "$(dirname "$0")/.."
profile="${PROFILE:-dev}"
dir=debug
[ "$profile" = release ] && dir=release
cargo build --locked --profile "$profile" -p orchestrator --bin swarm -p agent --bin agent \
  -p swarm-e2e --bin scale-hosts
exec "target/$dir/scale-hosts" "$@"
