#!/usr/bin/env bash
# The mass ablation (issue 16, docs/pipelines.md): integration method (cuboids, volumetric) x
# geometry source (a NeRF, the scenes' exact depth) x grid resolution, over the synthetic objects
# of graphs/scenes/ rendered as a dataset (20 views of 128 x 128), through the offline batch
# graphs at the sample's CPU NeRF settings (scripts/sample.sh). Prints, per cell, ADE, ALDE, APE
# and MnRE over the objects and the total integration time, then each object's ratio
# predicted/true for the method's default grid.
#
#   bash scripts/ablate-mass.sh [N2P_BINARY]          # default ./target/debug/n2p
#   N2P_ABLATION_GEOMETRY=depth bash scripts/ablate-mass.sh     # the depth rows only (seconds)
#
# "grid" is the volumetric solid's cell (grid_cell) and the cuboids' carving cell
# (carve_cell_ns), in field units. Every cell of the table integrates afresh (a new cache per
# invocation); the NeRFs are trained once per invocation and shared by the cells.
set -euo pipefail
cd "$(dirname "$0")/.."
n2p="$(realpath "${1:-./target/debug/n2p}")"
if [ -z "${N2P_PYTHON:-}" ]; then
  # shellcheck disable=SC1091
  source scripts/setup.sh >&2
fi
work="${N2P_ABLATION_DIR:-target/ablation}"
rm -rf "$work/cache" "$work/runs"
mkdir -p "$work/runs"
"$n2p" scene dataset graphs/scenes/*.ron --out "$work/data" --views 20 --size 128 >&2
export N2P_CACHE="$work/cache"
cpu_nerf=(--set steps=300 --set rays=2048 --set levels=12 --set log2_table=17 --set max_res=1024 --set hidden=32)
geometries="${N2P_ABLATION_GEOMETRY:-depth nerf}"

# cell GEOMETRY METHOD GRID: one batch run; its JSON events in $work/runs/GEOMETRY-METHOD-GRID.json.
cell() {
  local geometry=$1 method=$2 grid=$3 graph args
  if [ "$geometry" = nerf ]; then
    graph=graphs/abo500-offline.ron
    args=("${cpu_nerf[@]}")
  else
    graph=graphs/abo500-rgbd-offline.ron
    args=()
  fi
  if [ "$method" = cuboids ]; then
    args+=(--set method=cuboids --set c=0.6)
  else
    args+=(--set method=volumetric --set grid_cell="$grid")
  fi
  local out="$work/runs/$geometry-$method-$grid.json"
  "$n2p" graph run "$graph" --json --set dataset="$work/data" --set summary_dir="$work/out/$geometry-$method-$grid" "${args[@]}" \
    > "$out" 2> "$work/runs/$geometry-$method-$grid.err" \
    || { echo "error: $geometry $method $grid failed:" >&2; tail -20 "$work/runs/$geometry-$method-$grid.err" >&2; exit 1; }
  # The cuboids' carving cell is a node parameter, not a graph one: their rows use the default.
}

for geometry in $geometries; do
  cell "$geometry" cuboids 0.001953125
  for grid in 0.0078125 0.00390625 0.001953125; do
    cell "$geometry" volumetric "$grid"
  done
done

"$N2P_PYTHON" - "$work" "$n2p" <<'EOF'
import json, subprocess, sys, pathlib
work, n2p = pathlib.Path(sys.argv[1]), sys.argv[2]
rows, objects = [], {}
for f in sorted((work / "runs").glob("*.json")):
    geometry, method, grid = f.stem.split("-")
    events = [json.loads(l) for l in f.read_text().splitlines() if l.startswith("{")]
    integrate_ms = sum(e.get("duration_ms", 0) for e in events if e.get("event") == "node_finished" and e.get("kind") == "integrate")
    digest = next(e["outputs"]["metrics"] for e in events if e.get("event") in ("node_finished", "node_cached") and e.get("node") == "score" and "outputs" in e)
    m = json.loads(subprocess.run([n2p, "cache", "cat", digest], check=True, capture_output=True, text=True).stdout)
    label = "carve 1/512" if method == "cuboids" else "1/%d" % round(1 / float(grid))
    rows.append((geometry, method, label, m, integrate_ms / 1000))
    default_grid = "1/128" if geometry == "nerf" else "1/256"  # the graphs' grid_cell defaults
    if method == "cuboids" or label == default_grid:
        for o in m["objects"]:
            objects.setdefault(o["object"], {})[(geometry, method)] = o["predicted"] / o["truth"]
print(f"mass ablation: {len(rows[0][3]['objects'])} synthetic objects, 20 views of 128x128, offline materials")
print(f"{'geometry':9} {'method':11} {'grid':12} {'ADE kg':>8} {'ALDE':>6} {'APE':>6} {'MnRE':>6} {'integrate s':>12}")
for g, meth, label, m, secs in rows:
    print(f"{g:9} {meth:11} {label:12} {m['ade']:8.3f} {m['alde']:6.3f} {m['ape']:6.3f} {m['mnre']:6.3f} {secs:12.2f}")
cols = sorted({k for v in objects.values() for k in v})
print("\npredicted / true mass per object (volumetric at the graphs' default grid, 1/128 from a NeRF and 1/256 from depth; cuboids with c = 0.6):")
print(f"{'object':16}" + "".join(f"{g + ' ' + m:>20}" for g, m in cols))
for name in sorted(objects):
    print(f"{name:16}" + "".join(f"{objects[name].get(c, float('nan')):20.3f}" for c in cols))
EOF
