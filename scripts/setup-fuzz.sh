#!/usr/bin/env bash
# Installs what the fuzz targets (fuzz/, docs/fuzzing.md) need: cargo-fuzz from crates.io, run on the
# machine's nightly toolchain (libFuzzer's coverage instrumentation takes nightly-only rustc flags).
# Idempotent: re-running installs nothing when the pinned cargo-fuzz is there.
set -euo pipefail
cd "$(dirname "$0")/.."

CARGO_FUZZ_VERSION=0.13.2
if ! cargo +nightly --version >/dev/null 2>&1; then
  echo "setup-fuzz: no nightly toolchain (see 'rustup toolchain list'); cargo fuzz needs one" >&2
  exit 1
fi
if cargo fuzz --version 2>/dev/null | grep -qF "cargo-fuzz $CARGO_FUZZ_VERSION"; then
  echo "setup-fuzz: cargo-fuzz $CARGO_FUZZ_VERSION already installed"
else
  echo "setup-fuzz: installing cargo-fuzz $CARGO_FUZZ_VERSION"
  nice -n 10 cargo install cargo-fuzz --version "$CARGO_FUZZ_VERSION" --locked
fi
echo "setup-fuzz: done ($(cargo +nightly --version)). Run the targets with: bash scripts/fuzz.sh"
