#!/usr/bin/env bash
# The README's test command: builds every binary (the end-to-end tests start them), then runs
# every test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cargo build --workspace --bins --locked
# Skipped tests leave their reason here (swarm_e2e::record_skip); listed at the end.
skips="${CARGO_TARGET_DIR:-$PWD/target}/test-skips"
rm -rf "$skips"
# Unit and integration tests first, then the doctests. rustdoc links every doctest binary in
# $TMPDIR; on a machine whose /tmp is a small tmpfs that once killed the linker with SIGBUS, so
# the doctests link under target/ instead (the other tests keep /tmp: their socket paths must
# stay short).
cargo test --workspace --locked --lib --bins --tests
doc_tmp="${CARGO_TARGET_DIR:-$PWD/target}/doctest-tmp"
mkdir -p "$doc_tmp"
TMPDIR="$doc_tmp" cargo test --workspace --locked --doc
# No import circle between the modules of any crate, the architecture page true (its crates,
# their dependencies, every path it names), no file over 800 lines nor function over 150.
python3 scripts/module-cycles.py
python3 scripts/check-architecture.py
python3 scripts/check-sizes.py
# A green run that skipped tests says so: how many, and why (under CI=true they fail instead).
if [ -d "$skips" ] && [ -n "$(ls -A "$skips")" ]; then
  n=$(ls "$skips" | wc -l)
  echo "$n tests skipped (they passed without testing anything):"
  cat "$skips"/*.txt
fi
