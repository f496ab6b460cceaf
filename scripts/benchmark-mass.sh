#!/usr/bin/env bash
# The mass benchmark (issue 27, docs/pipelines.md "The mass benchmark"): procedurally generated
# objects (`n2p scene generate`, their own object seed, a split per object) through the offline
# batch graphs, from exact depth and from a NeRF at the sample's CPU settings, for each
# integration method. Prints, per cell, the paper's metrics, the ranges' coverage, mean log10
# width and interval score, and the geometry errors (median |area error|, median |enclosed volume
# error|, the geometry's share of the ALDE), then each object's predicted / true mass.
#
#   bash scripts/benchmark-mass.sh [N2P_BINARY]                 # default ./target/release/n2p, else debug
#   N2P_BENCH_SPLIT=val bash scripts/benchmark-mass.sh           # train | val | test (default val)
#   N2P_BENCH_GEOMETRY=depth bash scripts/benchmark-mass.sh      # depth | nerf | "depth nerf" (default)
#   N2P_BENCH_METHODS="volumetric cuboids" N2P_BENCH_LIMIT=20 ...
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
data="$work/data-$object_seed-$count"
# The benchmark is generated once per seed and count; delete the folder to render it again.
if [ ! -s "$data/benchmark.json" ]; then
  "$n2p" scene generate --out "$data" --count "$count" --object-seed "$object_seed" --views 20 --size 128 >&2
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
runs="$work/runs-$label-$split"
# Each cell replaces its own files only, so depth and NeRF runs of one label sit side by side.
mkdir -p "$runs"
cpu_nerf=(--set steps=300 --set rays=2048 --set levels=12 --set log2_table=17 --set max_res=1024 --set hidden=32)

for geometry in $geometries; do
  for method in $methods; do
    if [ "$geometry" = nerf ]; then graph=graphs/abo500-offline.ron; args=("${cpu_nerf[@]}"); else graph=graphs/abo500-rgbd-offline.ron; args=(); fi
    if [ "$method" = cuboids ]; then args+=(--set method=cuboids --set c=0.6); else args+=(--set method="$method"); fi
    # shellcheck disable=SC2206
    [ -n "${N2P_BENCH_EXTRA:-}" ] && args+=($N2P_BENCH_EXTRA)
    out="$runs/$geometry-$method.json"
    rm -f "$out" "$runs/$geometry-$method.err"
    started=$(date +%s)
    "$n2p" graph run "$graph" --json --set dataset="$(realpath "$data")" --set split="$split" \
      --set summary_dir="$(realpath -m "$work/out/$label-$split-$geometry-$method")" "${args[@]}" > "$out" 2> "$runs/$geometry-$method.err" \
      || { echo "error: $geometry $method failed:" >&2; tail -20 "$runs/$geometry-$method.err" >&2; exit 1; }
    echo "$geometry $method: $(( $(date +%s) - started )) s" >&2
  done
done

"$N2P_PYTHON" - "$runs" "$n2p" "$split" "$data" <<'PY'
import json, pathlib, subprocess, sys
runs, n2p, split, data = pathlib.Path(sys.argv[1]), sys.argv[2], sys.argv[3], pathlib.Path(sys.argv[4])
rows, objects = [], {}
for f in sorted(runs.glob("*.json")):
    geometry, method = f.stem.split("-", 1)
    events = [json.loads(l) for l in f.read_text().splitlines() if l.startswith("{")]
    digest = next(e["summary"]["outputs"]["metrics"][0] for e in events if e.get("event") == "run_finished")
    m = json.loads(subprocess.run([n2p, "cache", "cat", digest], check=True, capture_output=True, text=True).stdout)
    rows.append((geometry, method, m))
    for o in m["objects"]:
        objects.setdefault(o["object"], {})[(geometry, method)] = o["predicted"] / o["truth"]
bench = json.loads((data / "benchmark.json").read_text()) if (data / "benchmark.json").exists() else {}
n = len(rows[0][2]["objects"]) if rows else 0
print(f"mass benchmark: split {split}, {n} objects (object seed {bench.get('object_seed', '?')}), 20 views of 128x128, offline materials")
def f(v, d=3):
    return "-" if v is None else f"{v:.{d}f}"
head = f"{'geometry':8} {'method':11} {'ADE kg':>7} {'ALDE':>6} {'APE':>6} {'MnRE':>6} {'cover':>6} {'width':>6} {'IS':>6} {'|area|':>7} {'|encl|':>7} {'|matv|':>7} {'geomLDE':>7} {'>1.0':>5}"
print(head)
for g, meth, m in rows:
    geo = m.get("geometry") or {}
    heavy = sum(1 for o in m["objects"] if o["predicted"] > o["truth"])
    print(f"{g:8} {meth:11} {f(m['ade'])  :>7} {f(m['alde']):>6} {f(m['ape']):>6} {f(m['mnre']):>6} {f(m.get('coverage')):>6} {f(m.get('log10_width')):>6} {f(m.get('interval_score')):>6} "
          f"{f(geo.get('median_abs_area_error')):>7} {f(geo.get('median_abs_enclosed_volume_error')):>7} {f(geo.get('median_abs_material_volume_error')):>7} {f(geo.get('geometry_alde')):>7} {heavy:>3}/{len(m['objects'])}")
print("\n|area|, |encl|, |matv|: median absolute relative errors of surface area, enclosed and material volume; geomLDE: mean |ln| of the")
print("mass the measured geometry gives with the true materials over the true mass (the geometry's share of the ALDE); >1.0: objects predicted too heavy")
cols = sorted({k for v in objects.values() for k in v})
print("\npredicted / true mass per object:")
print(f"{'object':26}" + "".join(f"{g + ' ' + m:>22}" for g, m in cols))
for name in sorted(objects):
    print(f"{name:26}" + "".join(f"{objects[name].get(c, float('nan')):22.3f}" for c in cols))
PY
