#!/usr/bin/env bash
# The test command (README; .ci/run calls exactly this): set up, build, run every test, check
# every shipped graph with the shipped binary.
set -euo pipefail
cd "$(dirname "$0")/.."
# setup.sh exports what the tests need (N2P_CLIP_VOCAB), so it is sourced.
source scripts/setup.sh
export CARGO_INCREMENTAL=0
# After setup, a clean build and the tests write about 4 GiB more under target/ (the test
# binaries link wgpu, wasmtime and the object store); on a fuller disk the linker dies of a bus error or rustc of
# "No space left on device", far from the cause, so the shortage is said first.
mkdir -p target
free_kib=$(df -Pk target | awk 'NR == 2 { print $4 }')
if [ "${free_kib:-0}" -lt $((5 * 1024 * 1024)) ]; then
  echo "scripts/test.sh: warning: $((free_kib / 1024)) MiB free under $PWD/target; a clean build and the tests need about 5 GiB: free some space if the build fails" >&2
fi
# Layout rules first (seconds): no module import cycles, no oversized files.
python3 scripts/check-layout.py --self-test
python3 scripts/check-layout.py
python3 scripts/check-one-build.py --self-test
# How much of the graph files is still copied from one another (issue 29: a ratchet, at most the
# share now; docs/dsl.md).
python3 scripts/graph-duplication.py --quiet --max 0.15
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
# One build of each dependency for the binary and the tests: the test build must not compile a
# registry crate again with other features (scripts/check-one-build.py says why).
cargo build --workspace --locked --message-format=json-render-diagnostics > target/build-units.json
cargo test --workspace --locked --no-run --message-format=json-render-diagnostics > target/test-units.json
python3 scripts/check-one-build.py target/build-units.json target/test-units.json
cargo test --workspace --locked
# The cache soak, short: kills, concurrent processes, a full disk, damaged files (docs/caching.md).
./target/debug/soak --trials 3 --n2p ./target/debug/n2p
# Batch graphs (a foreach of their own or a used file's) read their dataset's splits.json when
# planning: a graph that does not check alone is checked against a stand-in dataset (as
# tests/integration/shipped.rs does), and its errors are printed from that second check.
mkdir -p target/abo-check && echo '{"train": ["a"], "val": ["b"], "test": ["c"]}' > target/abo-check/splits.json
for g in graphs/*.ron; do
  if alone=$(./target/debug/n2p graph check "$g" 2>&1); then
    printf '%s\n' "$alone"
  else
    ./target/debug/n2p graph check "$g" --set dataset="$PWD/target/abo-check"
  fi
done
