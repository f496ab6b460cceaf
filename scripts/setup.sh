#!/usr/bin/env bash
# Installs what n2p needs to build and test, idempotently: a Rust toolchain (checked), and a
# Vulkan driver for the wgpu backend's tests (Mesa's software lavapipe where no GPU driver is
# installed). Later stages add the ONNX Runtime library and the wasm32-wasip2 target here.
set -euo pipefail
if ! command -v cargo >/dev/null 2>&1; then
  echo "n2p needs a Rust toolchain (rustup, https://rustup.rs) with cargo on PATH" >&2
  exit 1
fi
need=()
for pkg in libvulkan1 mesa-vulkan-drivers; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" -ne 0 ] && ! command -v sudo >/dev/null 2>&1; then
    echo "n2p's GPU tests need ${need[*]}: install them (apt-get install ${need[*]})" >&2
    exit 1
  fi
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get install -y -q "${need[@]}" >/dev/null 2>&1 || { $SUDO apt-get update -q >/dev/null && $SUDO apt-get install -y -q "${need[@]}" >/dev/null; }
fi
# The Vulkan loader warns without a runtime directory; give it one.
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
