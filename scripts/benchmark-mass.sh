#!/usr/bin/env bash
# The mass benchmark (issue 27, docs/pipelines.md "The mass benchmark"): procedurally generated
# objects (`n2p scene generate`, their own object seed, a split per object) through the offline
# batch graphs, from exact depth and from a NeRF at the sample's CPU settings, for each
# integration method. Prints, per cell, the paper's metrics, the ranges' coverage, mean log10
# width and interval score, and the geometry errors (median |area error|, median |enclosed volume
# error|, the geometry's share of the ALDE), then each object's predicted / true mass.
# With N2P_BENCH_CELLS="default half" it also prints, per geometry, how far halving the grid cell
# moves each object's measured area and enclosed volume (issue 27's goal: at most 5%), and its mass.
#
#   bash scripts/benchmark-mass.sh [N2P_BINARY]                 # default ./target/release/n2p, else debug
#   N2P_BENCH_SPLIT=val bash scripts/benchmark-mass.sh           # train | val | test (default val)
#   N2P_BENCH_GEOMETRY=depth bash scripts/benchmark-mass.sh      # depth | nerf | "depth nerf" (default)
#   N2P_BENCH_METHODS="volumetric cuboids" N2P_BENCH_LIMIT=20 ...
#   N2P_BENCH_CELLS="default half"                            # volumetric also at half the graph's cell
#   N2P_BENCH_DATASET=fixtures bash scripts/benchmark-mass.sh  # the nine hand-made scenes instead
#
# `fixtures` renders graphs/scenes/*.ron (the nine hand-made objects: fixtures, never a basis
# for a default) at the same 20 views of 128 x 128, all in the test split; it replaces the
# earlier scripts/ablate-mass.sh.
#
# One run prints every row of docs/pipelines.md's table: each geometry x method, and with
# N2P_BENCH_CELLS the volumetric solid at half its graph's grid cell (1/512 from depth, 1/256
# from a NeRF: the grid-cell invariance of issue 27). The NeRFs are cached, so the extra rows
# re-run the integration only. N2P_BENCH_LABEL=before / after, with two builds, gives the
# before and after columns side by side.
#
# Choose defaults on train and val; run the test split once per change and report it.
set -euo pipefail
cd "$(dirname "$0")/.."
default_bin=./target/release/n2p
[ -x "$default_bin" ] || default_bin=./target/debug/n2p
n2p="$(realpath "${1:-$default_bin}")"
if [ -z "${N2P_PYTHON:-}" ]; then
  # shellcheck disable=SC1091
  source scripts/setup.sh >&2
fi
work="${N2P_BENCH_DIR:-target/benchmark}"
split="${N2P_BENCH_SPLIT:-val}"
count="${N2P_BENCH_COUNT:-240}"
object_seed="${N2P_BENCH_OBJECT_SEED:-1}"
geometries="${N2P_BENCH_GEOMETRY:-depth nerf}"
methods="${N2P_BENCH_METHODS:-volumetric cuboids}"
cells="${N2P_BENCH_CELLS:-default}"
if [ "${N2P_BENCH_DATASET:-generated}" = fixtures ]; then
  data="$work/fixtures"
  split=test
  [ -s "$data/splits.json" ] || "$n2p" scene dataset graphs/scenes/*.ron --out "$data" --views 20 --size 128 >&2
else
  data="$work/data-$object_seed-$count"
  # The benchmark is generated once per seed and count; delete the folder to render it again.
  if [ ! -s "$data/benchmark.json" ]; then
    "$n2p" scene generate --out "$data" --count "$count" --object-seed "$object_seed" --views 20 --size 128 >&2
  fi
fi
# A subset of the split (the first N scenes), for quick looks: its own splits file.
if [ -n "${N2P_BENCH_LIMIT:-}" ]; then
  sub="$work/subset-$object_seed-$count-$split-$N2P_BENCH_LIMIT"
  mkdir -p "$sub"
  ln -sfn "$(realpath "$data/scenes")" "$sub/scenes"
  cp "$data/filtered_product_weights.json" "$data/benchmark.json" "$sub/"
  "$N2P_PYTHON" - "$data/splits.json" "$sub/splits.json" "$split" "$N2P_BENCH_LIMIT" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
s[sys.argv[3]] = s[sys.argv[3]][: int(sys.argv[4])]
json.dump(s, open(sys.argv[2], "w"))
PY
  data="$sub"
fi
export N2P_CACHE="${N2P_BENCH_CACHE:-$work/cache}"
# N2P_BENCH_LABEL names this run's folder (to compare two builds); N2P_BENCH_EXTRA adds --set
# arguments to every run (a different `model` keys the materials apart in a shared cache).
label="${N2P_BENCH_LABEL:-run}"
runs="$work/runs-$label-$split${N2P_BENCH_DATASET:+-$N2P_BENCH_DATASET}"
# Each cell replaces its own files only, so depth and NeRF runs of one label sit side by side.
mkdir -p "$runs"
cpu_nerf=(--set steps=300 --set rays=2048 --set levels=12 --set log2_table=17 --set max_res=1024 --set hidden=32)

for geometry in $geometries; do
  # The graphs' grid_cell defaults; "half" halves them.
  if [ "$geometry" = nerf ]; then half_cell=0.00390625; else half_cell=0.001953125; fi
  for method in $methods; do
    for cell in $cells; do
      [ "$cell" = default ] || [ "$method" != cuboids ] || continue
      if [ "$geometry" = nerf ]; then graph=graphs/abo500-offline.ron; args=("${cpu_nerf[@]}"); else graph=graphs/abo500-rgbd-offline.ron; args=(); fi
      if [ "$method" = cuboids ]; then args+=(--set method=cuboids --set c=0.6); else args+=(--set method="$method"); fi
      row="$geometry-$method"
      if [ "$cell" = half ]; then args+=(--set grid_cell="$half_cell"); row="$row@half"; fi
      # shellcheck disable=SC2206
      [ -n "${N2P_BENCH_EXTRA:-}" ] && args+=($N2P_BENCH_EXTRA)
      out="$runs/$row.json"
      rm -f "$out" "$runs/$row.err"
      started=$(date +%s)
      "$n2p" graph run "$graph" --json --set dataset="$(realpath "$data")" --set split="$split" \
        --set summary_dir="$(realpath -m "$work/out/$label-$split-$row")" "${args[@]}" > "$out" 2> "$runs/$row.err" \
        || { echo "error: $row failed:" >&2; tail -20 "$runs/$row.err" >&2; exit 1; }
      echo "$row: $(( $(date +%s) - started )) s" >&2
    done
  done
done

"$N2P_PYTHON" - "$runs" "$n2p" "$split" "$data" <<'PY'
import json, pathlib, statistics, subprocess, sys
runs, n2p, split, data = pathlib.Path(sys.argv[1]), sys.argv[2], sys.argv[3], pathlib.Path(sys.argv[4])
rows, objects, shapes, halved = [], {}, {}, {}
for f in sorted(runs.glob("*.json")):
    geometry, method = f.stem.split("-", 1)
    events = [json.loads(l) for l in f.read_text().splitlines() if l.startswith("{")]
    digest = next(e["summary"]["outputs"]["metrics"][0] for e in events if e.get("event") == "run_finished")
    m = json.loads(subprocess.run([n2p, "cache", "cat", digest], check=True, capture_output=True, text=True).stdout)
    rows.append((geometry, method, m))
    for o in m["objects"]:
        objects.setdefault(o["object"], {})[(geometry, method)] = o["predicted"] / o["truth"]
        if method in ("volumetric", "volumetric@half") and o.get("geometry"):
            g = o["geometry"]
            at_cell = shapes if method == "volumetric" else halved
            at_cell.setdefault(o["object"], {})[geometry] = (g["area_error"], g["enclosed_volume_error"], g["geometry_mass_ratio"])
bench = json.loads((data / "benchmark.json").read_text()) if (data / "benchmark.json").exists() else {}
n = len(rows[0][2]["objects"]) if rows else 0
print(f"mass benchmark: split {split}, {n} objects (object seed {bench.get('object_seed', '?')}), 20 views of 128x128, offline materials")
def f(v, d=3):
    return "-" if v is None else f"{v:.{d}f}"
head = f"{'geometry':8} {'method':16} {'ADE kg':>7} {'ALDE':>6} {'APE':>6} {'MnRE':>6} {'cover':>6} {'width':>6} {'IS':>6} {'|area|':>7} {'|encl|':>7} {'|matv|':>7} {'geomLDE':>7} {'>1.0':>5}"
print(head)
for g, meth, m in rows:
    geo = m.get("geometry") or {}
    heavy = sum(1 for o in m["objects"] if o["predicted"] > o["truth"])
    print(f"{g:8} {meth.replace('@half', ', cell/2'):16} {f(m['ade'])  :>7} {f(m['alde']):>6} {f(m['ape']):>6} {f(m['mnre']):>6} {f(m.get('coverage')):>6} {f(m.get('log10_width')):>6} {f(m.get('interval_score')):>6} "
          f"{f(geo.get('median_abs_area_error')):>7} {f(geo.get('median_abs_enclosed_volume_error')):>7} {f(geo.get('median_abs_material_volume_error')):>7} {f(geo.get('geometry_alde')):>7} {heavy:>3}/{len(m['objects'])}")
print("\n|area|, |encl|, |matv|: median absolute relative errors of surface area, enclosed and material volume; geomLDE: mean |ln| of the")
print("mass the measured geometry gives with the true materials over the true mass (the geometry's share of the ALDE); >1.0: objects predicted too heavy")
cols = sorted({k for v in objects.values() for k in v})
print("\npredicted / true mass per object:")
print(f"{'object':26}" + "".join(f"{g + ' ' + m:>22}" for g, m in cols))
for name in sorted(objects):
    print(f"{name:26}" + "".join(f"{objects[name].get(c, float('nan')):22.3f}" for c in cols))
# Issue 27's cell invariance, per object: how far halving the grid cell moves the measured area
# and enclosed volume (the goal: at most 5%), where both cells ran.
for geometry in sorted({k for v in halved.values() for k in v}):
    moves = [
        tuple(abs((1 + h) / (1 + d) - 1) for h, d in zip(halved[name][geometry], shapes[name][geometry][:2]))
        for name in halved
        if geometry in halved[name] and geometry in shapes.get(name, {})
    ]
    # The mass too, per object of the split (issue 27 asks for 5%; the exact-depth unit test
    # prints a thin wall's mass at both cells, it does not assert it).
    mass = [
        abs(objects[name][(geometry, "volumetric@half")] / objects[name][(geometry, "volumetric")] - 1)
        for name in halved
        if (geometry, "volumetric@half") in objects.get(name, {}) and (geometry, "volumetric") in objects.get(name, {})
    ]
    if moves:
        area, encl = [m[0] for m in moves], [m[1] for m in moves]
        print(f"\n{geometry}: halving the cell moves the area by a median {statistics.median(area):.1%} ({sum(a <= 0.05 for a in area)}/{len(moves)} objects within 5%), "
              f"the enclosed volume by {statistics.median(encl):.1%} ({sum(e <= 0.05 for e in encl)}/{len(moves)} within 5%)"
              + (f", the mass by {statistics.median(mass):.1%} ({sum(m <= 0.05 for m in mass)}/{len(mass)} within 5%)" if mass else ""))
gcols = sorted({k for v in shapes.values() for k in v})
if gcols:
    print("\nvolumetric geometry per object, at the graph's cell: area and enclosed volume errors (relative), the measured geometry's mass with the true materials / true mass:")
    print(f"{'object':26}" + "".join(f"{g + ' area':>12}{g + ' encl':>12}{g + ' geom':>12}" for g in gcols))
    for name in sorted(shapes):
        cells = [shapes[name].get(g) for g in gcols]
        print(f"{name:26}" + "".join("".join(f"{v:12.3f}" for v in c) if c else " " * 36 for c in cells))
PY
