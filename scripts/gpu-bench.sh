#!/usr/bin/env bash
# The GPU figures, in one prepared script for a machine with a GPU: builds in release, runs the
# NeRF benchmark (every backend: the wgpu one on the hardware adapter, the CPU one beside it) and
# graphs/mass.ron on the synthetic table with the paper-sized field (backend gpu, target_psnr 25,
# the offline provider, a random-weight CLIP of ViT-B/16's size), and writes the figures as JSON.
#
#   bash scripts/gpu-bench.sh [OUT_DIR]          # default target/gpu-bench; OUT_DIR/figures.json
#
# CLIP runs on ONNX Runtime's CPU provider unless N2P_BENCH_CLIP_PROVIDER=cuda (which needs a
# CUDA build of ONNX Runtime; `provider: cuda` refuses to run without one).
# Set up once with network (`bash scripts/setup.sh`, which this script sources; it installs
# nothing that is already there); after that it needs none. Every stage has a time limit, so
# the whole script ends within 5 minutes of the build; a stage that runs out is recorded as such.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-target/gpu-bench}"
mkdir -p "$out"
out="$(cd "$out" && pwd)"
source scripts/setup.sh >/dev/null

echo "building in release" >&2
cargo build --release --locked --bin n2p >&2
cargo bench --locked -p n2p-nerf --bench nerf --no-run >&2
n2p="$PWD/target/release/n2p"

# 1. The NeRF benchmark: 60 s a backend at most; the CPU backend as it was before is left out
#    (it needs minutes; the CPU comparison is the 2-core build machine's figure).
echo "NeRF benchmark" >&2
rc=0
N2P_BENCH_JSON="$out/nerf.json" N2P_NERF_BUDGET_S=60 N2P_NERF_SKIP_BASELINE=1 \
  timeout 200 cargo bench --locked -p n2p-nerf --bench nerf >"$out/nerf.txt" 2>&1 || rc=$?
cat "$out/nerf.txt" >&2
[ "$rc" = 0 ] || echo "NeRF benchmark ended with status $rc" >&2

# 2. graphs/mass.ron end to end on one object, timed from the start of `graph run`.
clip="$out/clip-random-vit-b-16"
if [ ! -s "$clip/image.onnx" ]; then
  "$N2P_PYTHON" scripts/make_clip_onnx.py --config vit-b-16 --out "$clip" >&2
fi
if [ ! -s "$out/scene/transforms.json" ]; then
  "$n2p" scene synth graphs/scenes/table.ron --out "$out/scene" --views 30 --size 200 >&2
fi
rm -rf "$out/cache"
start=$(date +%s.%N)
mass_rc=0
timeout 150 "$n2p" graph run graphs/mass.ron --cache "$out/cache" \
  --set scene="$out/scene" --set backend=gpu --set target_psnr=25 --set clip_model="$clip" \
  --set clip_provider="${N2P_BENCH_CLIP_PROVIDER:-cpu}" --set provider=offline \
  --set report_dir="$out/report" --set export_dir="$out/export" >"$out/mass.txt" 2>&1 || mass_rc=$?
end=$(date +%s.%N)
cat "$out/mass.txt" >&2

gpu_name="$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1 || true)"
"$N2P_PYTHON" - "$out" "$start" "$end" "$mass_rc" "$gpu_name" <<'EOF'
import json, os, sys
out, start, end, rc, gpu = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
nerf = None
path = os.path.join(out, "nerf.json")
if os.path.exists(path):
    with open(path) as f:
        nerf = json.load(f)
figures = {
    "gpu": gpu or None,
    "nerf": nerf,
    "mass_ron": {"seconds": end - start, "exit_status": rc, "timed_out": rc == 124,
                 "log": os.path.join(out, "mass.txt")},
}
with open(os.path.join(out, "figures.json"), "w") as f:
    json.dump(figures, f, indent=2)
print(json.dumps(figures["mass_ron"]))
print("figures written to", os.path.join(out, "figures.json"))
EOF
