#!/usr/bin/env bash
# One shard of graphs/abo500.ron per array task; every task shares one cache in a bucket, and a
# gather job (abo500-gather.sbatch) computes the metrics and the summary page from it.
#   jid=$(sbatch --parsable deploy/slurm/abo500.sbatch --set clip_provider=cuda)
#   sbatch --dependency=afterok:"$jid" deploy/slurm/abo500-gather.sbatch --set clip_provider=cuda
# Arguments after the script name go to `n2p graph run` (give both jobs the same ones: a setting
# is part of every key). Fill in the bucket and the dataset below, or export them before sbatch.
#SBATCH --job-name=n2p-abo500
#SBATCH --array=0-9
#SBATCH --gpus=1
#SBATCH --cpus-per-task=8
#SBATCH --mem=32G
#SBATCH --time=08:00:00
#SBATCH --output=n2p-abo500-%A_%a.log
set -euo pipefail
# The shared cache; credentials come from the environment (AWS_ACCESS_KEY_ID and
# AWS_SECRET_ACCESS_KEY, or an instance role), never from this file. For a non-AWS endpoint, also
# export AWS_ENDPOINT (and AWS_ALLOW_HTTP=true for plain http).
export N2P_CACHE="${N2P_CACHE:-s3://YOUR-BUCKET/n2p-cache}"
N2P_GRAPH="${N2P_GRAPH:-graphs/abo500.ron}"
DATASET="${DATASET:-/shared/abo500}"
# --shard auto reads SLURM_ARRAY_TASK_ID, _MIN, _STEP and _COUNT: shard I of N, counted from 0.
status=0
n2p graph run "$N2P_GRAPH" --shard auto --keep-going --set dataset="$DATASET" "$@" || status=$?
# Exit code 4 is retryable (the endpoint was unreachable, a provider answered 429 or 5xx): put
# the task back in the queue, at most three times. Every finished node is already in the bucket.
if [ "$status" -eq 4 ] && [ "${SLURM_RESTART_COUNT:-0}" -lt 3 ] && command -v scontrol >/dev/null; then
  scontrol requeue "${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}"
fi
exit "$status"
