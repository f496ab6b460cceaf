#!/usr/bin/env bash
# The gather after the array job (abo500.sbatch): finds every item in the shared cache and only
# computes what reads them all (the metrics table, the summary page).
#   sbatch --dependency=afterok:"$jid" deploy/slurm/abo500-gather.sbatch [the array job's --set arguments]
# afterok: a shard that failed for good is not silently recomputed here on one machine; run it
# again (or drop the dependency to let the gather compute what is missing).
#SBATCH --job-name=n2p-abo500-gather
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=01:00:00
#SBATCH --output=n2p-abo500-gather-%j.log
set -euo pipefail
export N2P_CACHE="${N2P_CACHE:-s3://YOUR-BUCKET/n2p-cache}"
N2P_GRAPH="${N2P_GRAPH:-graphs/abo500.ron}"
DATASET="${DATASET:-/shared/abo500}"
n2p graph run "$N2P_GRAPH" --keep-going --set dataset="$DATASET" "$@"
