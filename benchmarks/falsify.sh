#!/usr/bin/env bash
# The falsification benchmark (docs/model.md §7, docs/falsification.md): random scenarios,
# each checked with several seeds; every seeded file `swarm check` calls `guaranteed` is
# launched as real processes (and explored by `swarm verify` when it has at most 4
# followers) and must converge with no safety and no contract violation. Prints the counts
# and every false guarantee; exits 1 when there is one.
#
#   bash benchmarks/falsify.sh [--scenarios N] [--seeds K] [--campaign-seed S] [--jobs J] [--csv FILE]
#
# Defaults: 200 scenarios x 3 seeds, campaign seed 7 (the test uses 2026), 2 jobs.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cargo build --workspace --bins --locked
args=(--scenarios 200 --seeds 3 --campaign-seed 7 --jobs 2)
# Options given on the command line come first: the first occurrence of a flag wins.
exec target/debug/falsify "$@" "${args[@]}"
