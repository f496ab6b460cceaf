#!/usr/bin/env bash
# Installs what n2p needs to build and test, idempotently: a Rust toolchain (checked), a Vulkan
# driver for the wgpu backend's tests (Mesa's software lavapipe where no GPU driver is installed),
# and OpenCLIP's BPE vocabulary (exported as N2P_CLIP_VOCAB; source this script to keep it).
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
# OpenCLIP's BPE vocabulary, from the PyPI open_clip_torch wheel (no torch needed to unpack it).
assets="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/target/n2p-assets"
vocab="$assets/bpe_simple_vocab_16e6.txt.gz"
if [ ! -s "$vocab" ]; then
  mkdir -p "$assets/wheels"
  python3 -m pip download -q --no-deps --disable-pip-version-check open_clip_torch -d "$assets/wheels" >/dev/null
  python3 - "$assets/wheels" "$vocab" <<'PY'
import glob, sys, zipfile
wheel = sorted(glob.glob(sys.argv[1] + "/open_clip_torch-*.whl"))[-1]
with zipfile.ZipFile(wheel) as z:
    data = z.read("open_clip/bpe_simple_vocab_16e6.txt.gz")
open(sys.argv[2], "wb").write(data)
PY
fi
export N2P_CLIP_VOCAB="$vocab"
