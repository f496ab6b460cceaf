#!/usr/bin/env bash
# The main job (README): set up, build, synthesise the sample scene (a mug with exact ground
# truth) and run the mass pipeline on it, on the CPU, in a few minutes. With a CLIP model in the
# store (`n2p models fetch ViT-B-32/openai`, or an export of the paper's ViT-B-16) it runs
# graphs/mass.ron, the paper's method; where no CLIP weights can be had (these build machines)
# it runs graphs/mass-offline.ron, the clearly labelled offline fallback. Extra arguments go to
# `n2p graph run` (e.g. --set density_prompt=...).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
cargo build --locked --bin n2p
n2p=./target/debug/n2p
if [ ! -s data/sample/transforms.json ]; then
  "$n2p" scene synth graphs/scenes/mug.ron --out data/sample --views 20 --size 128
fi
# A NeRF small enough for two CPU cores (the reference's is 20 000 steps of nerfacto).
cpu_nerf=(--set steps=300 --set rays=2048 --set levels=12 --set log2_table=17 --set max_res=1024 --set hidden=32)
clip="${N2P_SAMPLE_CLIP:-}"
if [ -z "$clip" ]; then
  for name in ViT-B-16/datacomp_xl_s13b_b90k ViT-B-32/openai; do
    if [ -s "$("$n2p" models path "$name")/image.onnx" ]; then clip="$name"; break; fi
  done
fi
# Not in the store: fetch the public ViT-B-32 export where the network allows (a resumable,
# checksummed download, about 600 MB); N2P_OFFLINE=1 skips the attempt.
if [ -z "$clip" ] && [ "${N2P_OFFLINE:-0}" != 1 ]; then
  echo "no CLIP model in the store; trying \`n2p models fetch ViT-B-32/openai\` (N2P_OFFLINE=1 skips this)" >&2
  if "$n2p" models fetch ViT-B-32/openai >&2; then
    clip=ViT-B-32/openai
  else
    echo "could not fetch it (no network to Hugging Face?)" >&2
  fi
fi
if [ -n "$clip" ]; then
  echo "running graphs/mass.ron with CLIP model $clip" >&2
  exec "$n2p" graph run graphs/mass.ron "${cpu_nerf[@]}" --set clip_model="$clip" "$@"
fi
echo "OFFLINE MODE: no CLIP weights on this machine (\`n2p models list\`), so graphs/mass-offline.ron runs:" >&2
echo "  materials are matched to the caption's text, one mixture for the whole object; not the paper's method." >&2
exec "$n2p" graph run graphs/mass-offline.ron "${cpu_nerf[@]}" "$@"
