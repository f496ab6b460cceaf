#!/usr/bin/env bash
# The test command (README; .ci/run calls exactly this): set up, build, run every test, check
# every shipped graph with the shipped binary.
set -euo pipefail
cd "$(dirname "$0")/.."
# setup.sh exports what the tests need (N2P_CLIP_VOCAB), so it is sourced.
source scripts/setup.sh
export CARGO_INCREMENTAL=0
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
cargo build --workspace --locked
cargo test --workspace --locked
for g in graphs/*.ron; do
  ./target/debug/n2p graph check "$g"
done
