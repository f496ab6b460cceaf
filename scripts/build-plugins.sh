#!/usr/bin/env bash
# Builds the plugin SDK's example and test plugins for wasm32-wasip2 (idempotent; cargo skips
# what is up to date) and copies the components to target/n2p-assets/plugins/. Sourced by
# scripts/setup.sh, which exports N2P_TEST_PLUGINS (that folder) for the tests.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if ! rustup target list --installed 2>/dev/null | grep -qx wasm32-wasip2; then
  rustup target add wasm32-wasip2 >/dev/null
fi
cargo build --quiet --release --locked --target wasm32-wasip2 --manifest-path "$root/plugins/Cargo.toml" \
  --target-dir "$root/target/plugins"
out="$root/target/n2p-assets/plugins"
mkdir -p "$out"
for wasm in "$root"/target/plugins/wasm32-wasip2/release/n2p_*.wasm; do
  cp -f "$wasm" "$out/$(basename "$wasm" | sed 's/^n2p_//; s/_/-/g')"
done
