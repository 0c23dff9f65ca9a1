#!/usr/bin/env bash
# Evaluate one shard of the queries: an array job, one task per shard (`--shard auto`). Each task
# writes its partial results, RESULTS/<method>/shards/part.<I>of<N>.json, for every method;
# merge.sbatch folds them into the results.
#
#   METHODS=sift DS=datasets/default RESULTS=results/default \
#     sbatch --array=0-3 --export=ALL deploy/slurm/eval.sbatch
#
# Environment:
#   REF_DATASET  the ref-dataset binary (default: ref-dataset on PATH)
#   DS           the dataset folder (required)
#   RESULTS      the results folder (required)
#   CACHE        the feature cache (default RESULTS/cache); missing features are extracted
#   METHODS      methods, comma-separated (default ensemble)
#   EVAL_ARGS    more eval flags, whitespace-separated (e.g. "--angles 0,90 --top-k 1024"); the
#                merge must be given the same
#   SHARDS       only to rerun task K of an N-task array alone (sbatch --array=K): set SHARDS=N,
#                and the shard is given as K/N (`--shard auto` would make it shard 0 of 1)
#SBATCH --job-name=ref-eval
set -euo pipefail

say() { echo "ref-slurm: $*"; }
die() { echo "ref-slurm: FAILED: $*" >&2; exit 1; }
now() { date +%s.%N; }
shard_arg() {
    if [ -n "${SHARDS:-}" ]; then
        [ -n "${SLURM_ARRAY_TASK_ID:-}" ] || die "SHARDS=$SHARDS is set but this is not an array task"
        [ "$SLURM_ARRAY_TASK_ID" -lt "$SHARDS" ] || die "array task $SLURM_ARRAY_TASK_ID is not below SHARDS=$SHARDS"
        echo "$SLURM_ARRAY_TASK_ID/$SHARDS"
    else
        echo auto
    fi
}
run() {
    say "run: $*"
    local t0 rc=0
    t0=$(now)
    "$@" || rc=$?
    say "cli_seconds=$(awk -v a="$t0" -v b="$(now)" 'BEGIN { printf "%.3f", b - a }') exit=$rc"
    [ "$rc" -eq 0 ] || { echo "ref-slurm: FAILED: ${1##*/} ${2:-} exited with status $rc" >&2; exit "$rc"; }
}

say "START $(now) job=${SLURM_JOB_ID:-none} task=${SLURM_ARRAY_TASK_ID:-none} host=$(hostname)"
: "${DS:?DS (the dataset folder) must be set}"
: "${RESULTS:?RESULTS (the results folder) must be set}"
shard=$(shard_arg)
read -r -a extra <<< "${EVAL_ARGS:-}"
run "${REF_DATASET:-ref-dataset}" eval --dataset "$DS" --out "$RESULTS" --cache "${CACHE:-$RESULTS/cache}" \
    --method "${METHODS:-ensemble}" --shard "$shard" "${extra[@]}"
say "END $(now)"
