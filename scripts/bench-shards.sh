#!/usr/bin/env bash
# Benchmark of a sharded batch on a shared bucket cache (issue 14), every figure from one run on
# one machine: graphs/abo500-offline.ron over the synthetic dataset (`n2p scene dataset
# graphs/scenes/*.ron`) at small CPU settings,
#   A. one process against s3://BUCKET/single,
#   B. three shard processes at once against s3://BUCKET/sharded, then the gather run,
#   C. cache hits: the same graph again from an empty local directory (every hit remote) and
#      from a warm one (every hit local).
# The bucket is moto's S3 server on 127.0.0.1 (what the tests use). Prints wall times, the
# ratio, bytes up and down per process (from the run summaries) and the hit latencies.
#
#   bash scripts/bench-shards.sh [N2P_BINARY]          # default ./target/debug/n2p
#
# Two cores limit the speed-up here: three shards share the cores the single process already
# used, so the ratio measures overhead, not the scale-out a cluster gets.
set -euo pipefail
cd "$(dirname "$0")/.."
n2p="$(realpath "${1:-./target/debug/n2p}")"
if [ -z "${N2P_PYTHON:-}" ]; then
  # shellcheck disable=SC1091
  source scripts/setup.sh >&2
fi
work="$(mktemp -d)"
port=$("$N2P_PYTHON" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
"$(dirname "$N2P_PYTHON")/moto_server" -H 127.0.0.1 -p "$port" > "$work/moto.log" 2>&1 &
moto=$!
trap 'kill $moto 2>/dev/null || true' EXIT
export AWS_ENDPOINT="http://127.0.0.1:$port" AWS_ALLOW_HTTP=true AWS_REGION=us-east-1
export AWS_ACCESS_KEY_ID=bench AWS_SECRET_ACCESS_KEY=bench
for _ in $(seq 100); do
  "$N2P_PYTHON" -c "import boto3; boto3.client('s3', endpoint_url='$AWS_ENDPOINT').create_bucket(Bucket='n2p-bench')" 2>/dev/null && break
  sleep 0.2
done

"$n2p" scene dataset graphs/scenes/*.ron --out "$work/data" --views 16 --size 64 >&2
settings=(--set dataset="$work/data" --set summary_dir="$work/out" --set steps=300 --set rays=1024
  --set levels=8 --set log2_table=14 --set max_res=512 --set hidden=16 --set dense_rays=20000)
graph=graphs/abo500-offline.ron

now() { date +%s.%N; }
# run NAME CACHE_PREFIX LOCAL [ARGS...]: one run, its stderr kept in $work/NAME.err.
run() {
  local name=$1 prefix=$2 local_dir=$3
  shift 3
  "$n2p" --cache "s3://n2p-bench/$prefix" --local-cache "$work/local/$local_dir" graph run "$graph" "${settings[@]}" "$@" \
    > "$work/$name.out" 2> "$work/$name.err" || { echo "error: run $name failed:" >&2; tail -20 "$work/$name.err" >&2; exit 1; }
}
transfer() { grep -o 'remote cache .*' "$work/$1.err" | sed 's/^remote cache [^:]*: //'; }
counts() { grep -E '^(ran|nothing)' "$work/$1.err" | tail -1; }

t0=$(now); run single single single; t1=$(now)
single=$(echo "$t1 - $t0" | bc)

t0=$(now)
pids=()
for i in 0 1 2; do
  run "shard$i" sharded "shard$i" --shard "$i/3" &
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
t1=$(now)
run gather sharded gather
t2=$(now)
shards=$(echo "$t1 - $t0" | bc)
gather=$(echo "$t2 - $t1" | bc)
total=$(echo "$t2 - $t0" | bc)

t0=$(now); run remote-hits single cold; t1=$(now); run local-hits single cold; t2=$(now)
remote=$(echo "$t1 - $t0" | bc)
localhits=$(echo "$t2 - $t1" | bc)
nodes=$(grep -o 'of [0-9]* nodes' "$work/remote-hits.err" | tail -1 | grep -o '[0-9]*')
cached_remote=$(grep -o '([0-9]* remote)' "$work/remote-hits.err" | grep -o '[0-9]*' || echo 0)

echo "sharded batch benchmark: $(ls "$work/data/scenes" | wc -l) scenes, $(nproc) cores, binary $n2p"
printf '  A. one process:                 %6.2f s   %s\n' "$single" "$(counts single)"
printf '     transfers:                   %s\n' "$(transfer single)"
for i in 0 1 2; do
  printf '  B. shard %d/3:                   %s\n' "$i" "$(grep -o 'shard [0-9]/3: .*' "$work/shard$i.err")"
  printf '     transfers:                   %s\n' "$(transfer "shard$i")"
done
printf '     three shards at once:        %6.2f s\n' "$shards"
printf '     gather:                      %6.2f s   %s\n' "$gather" "$(counts gather)"
printf '     transfers:                   %s\n' "$(transfer gather)"
printf '     shards + gather:             %6.2f s   (one process / sharded = %.2fx)\n' "$total" "$(echo "$single / $total" | bc -l)"
printf '  C. all hits remote (empty local): %6.2f s   %s\n' "$remote" "$(counts remote-hits)"
printf '     transfers:                   %s\n' "$(transfer remote-hits)"
printf '     all hits local (warm local): %6.2f s   %s\n' "$localhits" "$(counts local-hits)"
printf '     per cached node: remote %.1f ms, local %.1f ms (%s nodes, %s remote hits)\n' \
  "$(echo "$remote * 1000 / $nodes" | bc -l)" "$(echo "$localhits * 1000 / $nodes" | bc -l)" "$nodes" "$cached_remote"
