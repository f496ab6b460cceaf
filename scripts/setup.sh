#!/usr/bin/env bash
# Installs what n2p needs to build and test, idempotently. Today that is a Rust toolchain with
# cargo; later stages add the ONNX Runtime library and the wasm32-wasip2 target here.
set -euo pipefail
if ! command -v cargo >/dev/null 2>&1; then
  echo "n2p needs a Rust toolchain (rustup, https://rustup.rs) with cargo on PATH" >&2
  exit 1
fi
