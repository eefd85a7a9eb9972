#!/usr/bin/env bash
# The README's test command: builds every binary (the end-to-end tests start them), then runs
# every test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cargo build --workspace --bins --locked
# Unit and integration tests first, then the doctests. rustdoc links every doctest binary in
# $TMPDIR; on a machine whose /tmp is a small tmpfs that once killed the linker with SIGBUS, so
# the doctests link under target/ instead (the other tests keep /tmp: their socket paths must
# stay short).
cargo test --workspace --locked --lib --bins --tests
doc_tmp="${CARGO_TARGET_DIR:-$PWD/target}/doctest-tmp"
mkdir -p "$doc_tmp"
TMPDIR="$doc_tmp" cargo test --workspace --locked --doc
# No import circle between the modules of any crate (docs/ARCHITECTURE.md).
python3 scripts/module-cycles.py
