#!/usr/bin/env bash
# Merge the eval shards: RESULTS/<method>/recall.json, recall.csv, recall.md and
# RESULTS/recall_vs_angle.png, byte for byte what an unsharded `ref-dataset eval` writes. It
# fails (the job FAILED), naming them, when shards are missing or duplicated: rerun those with
# `sbatch --array=K` (see README.md) and merge again.
#
#   METHODS=sift DS=datasets/default RESULTS=results/default \
#     sbatch --dependency=afterok:EVAL_JOBID --export=ALL deploy/slurm/merge.sbatch
#
# Environment: REF_DATASET, DS, RESULTS, CACHE, METHODS and EVAL_ARGS, the same as the eval
# shards' (eval.sbatch).
#SBATCH --job-name=ref-merge
set -euo pipefail

say() { echo "ref-slurm: $*"; }
die() { echo "ref-slurm: FAILED: $*" >&2; exit 1; }
now() { date +%s.%N; }
run() {
    say "run: $*"
    local t0 rc=0
    t0=$(now)
    "$@" || rc=$?
    say "cli_seconds=$(awk -v a="$t0" -v b="$(now)" 'BEGIN { printf "%.3f", b - a }') exit=$rc"
    [ "$rc" -eq 0 ] || { echo "ref-slurm: FAILED: ${1##*/} ${2:-} exited with status $rc" >&2; exit "$rc"; }
}

say "START $(now) job=${SLURM_JOB_ID:-none} host=$(hostname)"
: "${DS:?DS (the dataset folder) must be set}"
: "${RESULTS:?RESULTS (the results folder) must be set}"
read -r -a extra <<< "${EVAL_ARGS:-}"
run "${REF_DATASET:-ref-dataset}" eval --dataset "$DS" --out "$RESULTS" --cache "${CACHE:-$RESULTS/cache}" \
    --method "${METHODS:-ensemble}" --merge "${extra[@]}"
say "END $(now)"
