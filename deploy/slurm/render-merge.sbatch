#!/usr/bin/env bash
# Merge the render shards of one trajectory: the unsharded render over the joined folder. It
# verifies (does not re-render) the images the shards wrote, folds their manifests into
# DS/manifest.json and, once both trajectories are complete, writes the queries' ground truth
# (DS/<query>/ground_truth.json). It locks the whole dataset folder: merge the reference
# trajectory, then the query trajectory (submit.sh chains them), never both at once.
#
#   TRAJ=brown DS=datasets/default sbatch --dependency=afterok:JOBID --export=ALL deploy/slurm/render-merge.sbatch
#
# Environment: REF_DATASET, DS, TRAJ, SCENE, CONDITIONS and RENDER_ARGS, the same as the
# shards' (render.sbatch): a merge with another rig, size or conditions is refused.
#SBATCH --job-name=ref-render-merge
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
: "${TRAJ:?TRAJ (brown, yellow or a trajectory file) must be set}"
read -r -a extra <<< "${RENDER_ARGS:-}"
run "${REF_DATASET:-ref-dataset}" render --scene "${SCENE:-city}" --traj "$TRAJ" \
    --conditions "${CONDITIONS:-revisit}" --out "$DS" "${extra[@]}"
say "END $(now)"
