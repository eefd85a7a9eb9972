#!/usr/bin/env bash
# The decoding of messages from other hosts under Miri (undefined behaviour is an error): the
# unit tests of broker-free-ipc's zenoh::wire (a valid message, every kind of malformed one,
# a property test over arbitrary bytes behind a valid header). Installs the nightly toolchain's
# miri and rust-src components when missing.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! rustup toolchain list | grep -q '^nightly'; then
  rustup toolchain install nightly --profile minimal
fi
if ! rustup +nightly component list --installed | grep -q '^miri'; then
  rustup +nightly component add miri rust-src
fi
# The property test's case count under Miri (it interprets every case).
export PROPTEST_CASES="${PROPTEST_CASES:-64}"
MIRIFLAGS="${MIRIFLAGS:--Zmiri-disable-isolation}" \
  cargo +nightly miri test -p broker-free-ipc --features zenoh --lib zenoh::wire
