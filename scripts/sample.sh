#!/usr/bin/env bash
# The main job (README): set up, build, and run the sample pipeline.
# The NeRF2Physics mass pipeline (graphs/mass.ron on a synthetic sample scene) replaces the
# metrics graph here when its nodes land; until then this runs the pipeline that exists.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
cargo build --locked --bin n2p
if [ -f graphs/mass.ron ]; then
  exec ./target/debug/n2p graph run graphs/mass.ron "$@"
fi
echo "note: graphs/mass.ron is not part of this build yet; running graphs/metrics.ron" >&2
./target/debug/n2p graph run graphs/metrics.ron --set predicted_kg=1.8 --set measured_kg=2.1 "$@"
