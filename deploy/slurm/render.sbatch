#!/usr/bin/env bash
# Render one shard of a trajectory: an array job, one task per shard (`--shard auto`).
#
#   TRAJ=brown DS=datasets/default sbatch --array=0-7 --export=ALL deploy/slurm/render.sbatch
#
# Environment (exported by sbatch --export=ALL, as deploy/slurm/submit.sh does):
#   REF_DATASET  the ref-dataset binary (default: ref-dataset on PATH)
#   DS           the dataset folder (required; on the shared filesystem)
#   TRAJ         brown, yellow or the path of a trajectory file (required)
#   SCENE        the scene (default city)
#   CONDITIONS   the flight-conditions preset or file (default revisit)
#   RENDER_ARGS  more render flags, whitespace-separated (e.g. "--cams 8 --size 640x480")
#   SHARDS       only to rerun task K of an N-task array alone (sbatch --array=K): set SHARDS=N,
#                and the shard is given as K/N (`--shard auto` would make it shard 0 of 1)
# Writes the shard's images, depth and poses into DS/<trajectory>/ and its own manifest,
# DS/manifest.<trajectory>.shard<I>of<N>.json; render-merge.sbatch folds the shards together.
#SBATCH --job-name=ref-render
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
: "${TRAJ:?TRAJ (brown, yellow or a trajectory file) must be set}"
shard=$(shard_arg)
read -r -a extra <<< "${RENDER_ARGS:-}"
run "${REF_DATASET:-ref-dataset}" render --scene "${SCENE:-city}" --traj "$TRAJ" \
    --conditions "${CONDITIONS:-revisit}" --out "$DS" --shard "$shard" "${extra[@]}"
say "END $(now)"
