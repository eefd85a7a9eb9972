#!/usr/bin/env bash
# A long soak of a swarm over three network-namespace hosts on this machine (tests/src/netlab/):
# one `async` run after another, each with a fault (an agent killed, a link flapped, a
# `swarm host` restarted), reporting each run's outcome, the long-lived hosts' memory and open
# files at the start and the end, and what was left (nothing may be). Needs root and iproute2.
# Prints a Markdown table (docs/guide/src/performance.md, "Soak"). Extra arguments go to `soak`
# (--minutes 30 --run-s 150 --fault-at-s 60 --flap-ms 1000 --followers 6 --tick-hz 2
# --out REPORT.md). PROFILE=release builds and runs release binaries. Not run by CI.
set -euo pipefail
cd "$(dirname "$0")/.."
profile="${PROFILE:-dev}"
dir=debug
[ "$profile" = release ] && dir=release
cargo build --locked --profile "$profile" -p orchestrator --bin swarm -p agent --bin agent \
  -p swarm-e2e --bin soak
exec "target/$dir/soak" "$@"
