#!/usr/bin/env bash
# The README's test command: builds every binary (the end-to-end tests start them), then runs
# every test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cargo build --workspace --bins --locked
cargo test --workspace --locked
# No import circle between the modules of any crate (docs/ARCHITECTURE.md).
python3 scripts/module-cycles.py
