#!/usr/bin/env bash
# The no-change re-run (issue 15's target: 50 ms or less), whole process, median of 7, for
# graphs/mass.ron and graphs/mass-offline.ron with real-size artifacts: a random-weight CLIP with
# ViT-B's 512-d embeddings and a tiny tower (`make_clip_onnx.py --config tiny-512`, generated once
# into target/n2p-assets/models) and the graphs' default 100 000 source points, on the sample mug with the sample's CPU NeRF. Also
# prints a baseline (`n2p nodes list`: process start) and where a no-op run's time goes (the
# `N2P_TIMINGS=1` phase breakdown of one run).
#
#   bash scripts/bench-noop.sh [N2P_BINARY]          # default ./target/debug/n2p
set -euo pipefail
cd "$(dirname "$0")/.."
n2p="$(realpath "${1:-./target/debug/n2p}")"
if [ -z "${N2P_PYTHON:-}" ]; then
  # shellcheck disable=SC1091
  source scripts/setup.sh >&2
fi
clip=target/n2p-assets/models/clip-random-tiny-512
if [ ! -s "$clip/model.json" ]; then
  "$N2P_PYTHON" scripts/make_clip_onnx.py --config tiny-512 --out "$clip" >&2
fi
work="${N2P_NOOP_DIR:-$(mktemp -d)}"
export N2P_CACHE="$work/cache"
"$n2p" scene synth graphs/scenes/mug.ron --out "$work/mug" --views 20 --size 128 >&2
# Files a minute old: fresher ones are never trusted by their fingerprint (docs/caching.md).
find "$work/mug" -exec touch -d '1 minute ago' {} +
nerf=(--set steps=300 --set rays=2048 --set levels=12 --set log2_table=17 --set max_res=1024 --set hidden=32)
common=(--set scene="$work/mug" --set report_dir="$work/out/report" --set export_dir="$work/out/export")

median_ms() {
  local times=()
  for _ in 1 2 3 4 5 6 7; do
    local t0 t1
    t0=$(date +%s%N)
    "$@" > /dev/null 2>&1
    t1=$(date +%s%N)
    times+=($(((t1 - t0) / 1000)))
  done
  printf '%s\n' "${times[@]}" | sort -n | sed -n 4p | awk '{printf "%.1f", $1 / 1000}'
}

echo "no-op re-run benchmark, $(nproc) cores, binary $n2p"
printf '  baseline: n2p nodes list                 %6s ms\n' "$(median_ms "$n2p" nodes list)"
for g in mass mass-offline; do
  args=("${common[@]}" "${nerf[@]}")
  [ "$g" = mass ] && args+=(--set clip_model="$PWD/$clip")
  "$n2p" graph run "graphs/$g.ron" "${args[@]}" > "$work/$g.first" 2>&1 || { tail -20 "$work/$g.first" >&2; exit 1; }
  "$n2p" graph run "graphs/$g.ron" "${args[@]}" > /dev/null 2>&1
  points=$(ls -S "$work/cache/blobs"/*/* | head -3 | xargs -n1 du -h | awk '{print $1}' | paste -sd' ' -)
  printf '  %-14s no change, whole process: %6s ms   (%s)\n' "graphs/$g.ron" "$(median_ms "$n2p" graph run "graphs/$g.ron" "${args[@]}")" \
    "$(N2P_TIMINGS=1 "$n2p" graph run "graphs/$g.ron" "${args[@]}" 2>&1 >/dev/null | grep -E '^(nothing|ran)' | tail -1)"
  echo "    where the time goes (one run):"
  N2P_TIMINGS=1 "$n2p" graph run "graphs/$g.ron" "${args[@]}" 2>&1 >/dev/null | grep '^timing' | sed 's/^/      /'
  echo "    largest artifacts in the cache: $points"
done
du -sh "$work/cache" | awk '{print "  cache: " $1}'
