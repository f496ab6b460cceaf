#!/usr/bin/env bash
# Runs every shipped graph at the sample's settings (the sample's mug, 20 views of 128 px, the
# sample's CPU NeRF; the CLIP graphs with the random test CLIP; the batch graphs over a
# two-scene synthetic dataset) with one shared cache, and prints each graph's output digests,
# one `graph output digest` line each, sorted. Two builds give the same lines when a change
# kept every result byte for byte:
#
#   bash scripts/graph-digests.sh ./target/debug/n2p > after.txt && diff before.txt after.txt
#
# Needs what scripts/setup.sh provides (N2P_TEST_CLIP, the example plugins); sources it when
# N2P_TEST_CLIP is unset.
set -euo pipefail
cd "$(dirname "$0")/.."
n2p="$(realpath "${1:-./target/debug/n2p}")"
if [ -z "${N2P_TEST_CLIP:-}" ]; then
  # shellcheck disable=SC1091
  source scripts/setup.sh >&2
fi
work="${N2P_DIGESTS_DIR:-$(mktemp -d)}"
mkdir -p "$work"
export N2P_CACHE="$work/cache"
"$n2p" scene synth graphs/scenes/mug.ron --out "$work/data/sample" --views 20 --size 128 >&2
"$n2p" scene dataset graphs/scenes/mug.ron graphs/scenes/plastic_box.ron --out "$work/data/abo" --views 8 --size 64 >&2

# The sample's NeRF (scripts/sample.sh), and sizes that keep the rest to seconds.
declare -A value=(
  [scene]="$work/data/sample" [dataset]="$work/data/abo" [split]=test [clip_model]="$N2P_TEST_CLIP"
  [steps]=300 [rays]=2048 [levels]=12 [log2_table]=17 [max_res]=1024 [hidden]=32
  [source_rays]=20000 [dense_rays]=40000 [source_samples]=20000 [dense_samples]=40000 [samples]=20000
  [report_dir]="$work/out/report" [export_dir]="$work/out/export" [summary_dir]="$work/out/summary"
  [predicted_kg]=2.5 [measured_kg]=2.0
)
for g in graphs/*.ron; do
  # Every parameter --set reaches (the graph's, its params_from files', the graphs it uses').
  # A batch graph (its own foreach, or a used file's) plans only with its dataset's splits.
  listed=$("$n2p" graph params "$g" 2>/dev/null) || listed=$("$n2p" graph params "$g" --set "dataset=${value[dataset]}")
  declared=$(echo "$listed" | grep -o '^[a-z_0-9]*' | sort -u)
  args=()
  for p in $declared; do
    if [ -n "${value[$p]:-}" ]; then args+=(--set "$p=${value[$p]}"); fi
  done
  name=$(basename "$g" .ron)
  "$n2p" graph run "$g" --json "${args[@]}" > "$work/$name.ndjson" 2> "$work/$name.err" || {
    echo "error: $g failed; see $work/$name.err" >&2
    tail -20 "$work/$name.err" >&2
    exit 1
  }
  python3 - "$name" "$work/$name.ndjson" <<'EOF'
import json, sys
name, path = sys.argv[1], sys.argv[2]
summary = None
for line in open(path):
    line = line.strip()
    if line.startswith("{"):
        v = json.loads(line)
        if v.get("event") == "run_finished":
            summary = v["summary"]
if summary is None:
    sys.exit(f"error: no run summary with outputs in {path}")
for out, digests in sorted(summary["outputs"].items()):
    print(name, out, " ".join(digests))
EOF
done | sort
