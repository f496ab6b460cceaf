#!/usr/bin/env bash
# The photos-alone benchmark (issue 31, docs/scenes.md "Photos alone: the benchmark"): each
# shipped object (graphs/scenes/*.ron) on floors and backdrops of several textures and colours,
# rendered without alpha or depth, through the NeRF mass graph; beside it the same object
# rendered with its silhouette as alpha (the masked scene). Prints, per object, size and
# surroundings: the masks the run found (physics_export's masks/) against the true silhouettes
# (IoU per view: the median and the share of views at 0.9 or more), the views dropped, and the
# photos-alone mass against the masked scene's.
#
#   bash scripts/benchmark-photos.sh [N2P_BINARY]            # default ./target/release/n2p, else debug
#   N2P_PHOTOS_OBJECTS="mug toolbox" N2P_PHOTOS_SIZES=128 N2P_PHOTOS_SURROUNDINGS="wood slate" ...
#   N2P_PHOTOS_EXTRA="--refresh object"       # more `n2p graph run` arguments for every run
#
# Goals (issue 31): IoU at least 0.9 on 90% of views, and at 128 px the photos-alone mass within
# 20% of the masked one for every shipped object. The NeRFs and everything else are cached under
# the work folder, so a second run re-does only what changed.
set -euo pipefail
cd "$(dirname "$0")/.."
default_bin=./target/release/n2p
[ -x "$default_bin" ] || default_bin=./target/debug/n2p
n2p="$(realpath "${1:-$default_bin}")"
if [ -z "${N2P_PYTHON:-}" ]; then
  # shellcheck disable=SC1091
  source scripts/setup.sh >&2
fi
work="$(realpath -m "${N2P_PHOTOS_DIR:-target/benchmark-photos}")"
objects="${N2P_PHOTOS_OBJECTS:-bottle kettlebell mug ottoman planter plastic_box shelf table toolbox}"
sizes="${N2P_PHOTOS_SIZES:-64 128}"
surroundings="${N2P_PHOTOS_SURROUNDINGS:-wood carpet slate}"
graph="$(realpath "${N2P_PHOTOS_GRAPH:-graphs/mass-offline.ron}")"
export N2P_CACHE="$work/cache"
mkdir -p "$work/descs" "$work/scenes" "$work/runs" "$work/out"

# The surroundings: a floor texture and a backdrop colour each, none of them a colour the
# objects are tuned against (the objects' own textures are in their descriptions).
surroundings_ron() {
  case "$1" in
    wood) echo 'Surroundings(floor: Some(Floor(size: 4.0, texture: Wood(light: (0.8, 0.65, 0.45), dark: (0.5, 0.35, 0.2), ring: 0.02))), backdrop: (0.5, 0.55, 0.6))' ;;
    carpet) echo 'Surroundings(floor: Some(Floor(size: 4.0, texture: Fabric(warp: (0.45, 0.12, 0.1), weft: (0.6, 0.3, 0.2), period: 0.008))), backdrop: (0.85, 0.8, 0.7))' ;;
    slate) echo 'Surroundings(floor: Some(Floor(size: 4.0, texture: Solid(color: (0.22, 0.23, 0.26)))), backdrop: (0.95, 0.95, 0.95))' ;;
    metal) echo 'Surroundings(floor: Some(Floor(size: 4.0, texture: BrushedMetal(color: (0.6, 0.6, 0.62)))), backdrop: (0.2, 0.25, 0.3))' ;;
    *) echo "unknown surroundings \`$1\` (wood, carpet, slate, metal)" >&2; return 1 ;;
  esac
}

# The NeRF at each size: 64 px as the photos-alone test, 128 px as the sample's CPU settings
# with the 600 steps a field needs to learn the floor.
nerf_args() {
  case "$1" in
    64) echo "--set steps=400 --set rays=1024 --set levels=8 --set log2_table=14 --set max_res=128 --set hidden=32" ;;
    *) echo "--set steps=600 --set rays=2048 --set levels=12 --set log2_table=17 --set max_res=1024 --set hidden=32" ;;
  esac
}
views_at() { if [ "$1" = 64 ]; then echo 24; else echo 30; fi; }

# A scene rendered from a description: with alpha (masked) or without, depth maps removed.
render() {
  local desc=$1 out=$2 size=$3 alpha=$4
  [ -s "$out/transforms.json" ] && return 0
  local extra=()
  [ "$alpha" = no ] && extra=(--no-alpha)
  "$n2p" scene synth "$desc" --out "$out" --views "$(views_at "$size")" --size "$size" "${extra[@]}" >/dev/null
  "$N2P_PYTHON" - "$out/transforms.json" <<'PY'
import json, sys
p = sys.argv[1]
t = json.load(open(p))
for f in t["frames"]:
    f.pop("depth_file_path", None)
json.dump(t, open(p, "w"), indent=1)
PY
}

run_graph() {
  local scene=$1 name=$2 size=$3
  # shellcheck disable=SC2046
  if "$n2p" graph run "$graph" --json --set scene="$scene" $(nerf_args "$size") \
      --set export_dir="$work/out/$name" --set report_dir="$work/out/$name/report" ${N2P_PHOTOS_EXTRA:-} \
      > "$work/runs/$name.ndjson" 2> "$work/runs/$name.err"; then
    echo "  $name: ok" >&2
  else
    echo "  $name: failed (see $work/runs/$name.err)" >&2
  fi
}

for o in $objects; do
  for s in $surroundings; do
    # The description with its surroundings as the last field of the top-level struct.
    "$N2P_PYTHON" - "graphs/scenes/$o.ron" "$(surroundings_ron "$s")" > "$work/descs/$o-$s.ron" <<'PY'
import sys
text = open(sys.argv[1]).read().rstrip()
assert text.endswith(")"), f"{sys.argv[1]}: not a RON struct"
print(text[:-1].rstrip().rstrip(",") + ",\n    surroundings: Some(" + sys.argv[2] + "),\n)")
PY
  done
done
first_surroundings="${surroundings%% *}"
for size in $sizes; do
  for o in $objects; do
    echo "$o at $size px" >&2
    # The masked scene: alpha is the object's silhouette, so its surroundings do not reach the
    # field (the images' background is white); one masked scene serves every surroundings.
    render "$work/descs/$o-$first_surroundings.ron" "$work/scenes/$o-$size-masked" "$size" yes
    run_graph "$work/scenes/$o-$size-masked" "$o-$size-masked" "$size"
    for s in $surroundings; do
      render "$work/descs/$o-$s.ron" "$work/scenes/$o-$size-$s" "$size" no
      run_graph "$work/scenes/$o-$size-$s" "$o-$size-$s" "$size"
    done
  done
done

"$N2P_PYTHON" - "$n2p" "$work" "$objects" "$sizes" "$surroundings" <<'PY'
import json, os, subprocess, sys
import numpy as np
from PIL import Image

n2p, work, objects, sizes, surroundings = sys.argv[1], sys.argv[2], sys.argv[3].split(), sys.argv[4].split(), sys.argv[5].split()
env = dict(os.environ, N2P_CACHE=os.path.join(work, "cache"))

def summary(name):
    try:
        for line in open(os.path.join(work, "runs", name + ".ndjson")):
            e = json.loads(line)
            if e.get("event") == "run_finished":
                return e["summary"]
    except (OSError, ValueError):
        pass
    return None

def failure(name):
    """The first failed node and its message, from the run's events."""
    try:
        for line in open(os.path.join(work, "runs", name + ".ndjson")):
            e = json.loads(line)
            if e.get("event") == "node_failed":
                return f"{e.get('node')}: {e.get('message', e.get('error', ''))}"[:140]
    except (OSError, ValueError):
        pass
    try:
        lines = [l for l in open(os.path.join(work, "runs", name + ".err")).read().splitlines() if l.strip()]
    except OSError:
        return "did not run"
    return (lines[-1] if lines else "failed")[:140]

def mass(name):
    digest = ((summary(name) or {}).get("outputs", {}).get("mass") or [None])[0]
    if not digest:
        return None
    m = json.loads(subprocess.run([n2p, "cache", "cat", digest], check=True, capture_output=True, text=True, env=env).stdout)
    if m.get("low") is None:
        return None
    return (m["low"] + m["high"]) / 2.0

def truth(scene):
    try:
        return json.load(open(os.path.join(scene, "ground_truth.json"))).get("mass_kg")
    except (OSError, ValueError):
        return None

def poses(scene):
    t = json.load(open(os.path.join(scene, "transforms.json")))
    return {f["file_path"]: np.array(f["transform_matrix"]) for f in t["frames"]}

def ious(name, masked_scene, photos_scene):
    index_path = os.path.join(work, "out", name, "masks", "index.json")
    if not os.path.exists(index_path):
        return None, 0
    truth_poses, own = poses(masked_scene), poses(photos_scene)
    out, dropped = [], 0
    for e in json.load(open(index_path)):
        img = e["image"]
        if img not in truth_poses or not np.allclose(truth_poses[img], own[img], atol=1e-9):
            raise SystemExit(f"{name}: view {img} is not the masked scene's view; the renders differ")
        silhouette = np.array(Image.open(os.path.join(masked_scene, img)).convert("RGBA"))[..., 3] > 0
        found = np.array(Image.open(os.path.join(work, "out", name, e["mask"])).convert("L")) > 0
        dropped += e["object_pixels"] == 0
        union = (silhouette | found).sum()
        out.append(1.0 if union == 0 else float((silhouette & found).sum()) / float(union))
    return out, dropped

rows, all_iou, within = [], {}, {}
print("| object | px | surroundings | views | dropped | IoU median | IoU >= 0.9 | masked kg | photos kg | ratio | truth kg |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for size in sizes:
    for o in objects:
        masked_name = f"{o}-{size}-masked"
        masked_scene = os.path.join(work, "scenes", masked_name)
        m = mass(masked_name)
        for s in surroundings:
            name = f"{o}-{size}-{s}"
            p = mass(name)
            if p is None:
                print(f"| {o} | {size} | {s} | failed: {failure(name)} | | | | {'' if m is None else f'{m:.3f}'} | | | |")
                all_iou.setdefault(size, []).append(None)
                within.setdefault(size, []).append(False)
                continue
            iou, dropped = ious(name, masked_scene, os.path.join(work, "scenes", name))
            iou = iou or []
            all_iou.setdefault(size, []).extend(iou)
            ratio = p / m if m else float("nan")
            within.setdefault(size, []).append(m is not None and abs(ratio - 1.0) <= 0.2)
            good = sum(v >= 0.9 for v in iou)
            t = truth(masked_scene)
            med = f"{np.median(iou):.3f}" if iou else "-"
            print(f"| {o} | {size} | {s} | {len(iou)} | {dropped} | {med} | {good}/{len(iou)} | "
                  f"{'' if m is None else f'{m:.3f}'} | {p:.3f} | {ratio:.2f} | {'' if t is None else f'{t:.3f}'} |")
print()
for size in sizes:
    v = [x for x in all_iou.get(size, []) if x is not None]
    failed = sum(x is None for x in all_iou.get(size, []))
    w = within.get(size, [])
    print(f"{size} px: views with IoU >= 0.9: {sum(x >= 0.9 for x in v)}/{len(v)} ({100.0 * sum(x >= 0.9 for x in v) / max(len(v), 1):.1f}%); "
          f"runs failed: {failed}; photos-alone mass within 20% of the masked: {sum(w)}/{len(w)}")
PY
