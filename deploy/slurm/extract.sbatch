#!/usr/bin/env bash
# Extract local features for one shard of the dataset's images into the shared evaluation
# cache (an array job; shard I of N extracts the images with position % N == I), so that the
# eval shards find every feature cached instead of each extracting all the references.
#
#   METHODS=sift,ensemble DS=datasets/default RESULTS=results/default \
#     sbatch --array=0-3 --export=ALL deploy/slurm/extract.sbatch
#
# Environment:
#   REF_DATASET   the ref-dataset binary (default: ref-dataset on PATH)
#   DS            the dataset folder (required)
#   RESULTS       the results folder (required unless CACHE is set)
#   CACHE         the feature cache (default RESULTS/cache, eval's default)
#   METHODS       eval's methods, comma-separated (default ensemble); each is mapped to the
#                 extractors it needs: ensemble = ref + rord, a+b = a and b, rord-style = rord;
#                 method files (.toml, .json) are left to eval, which extracts what is missing
#   EXTRACT_ARGS  more extract flags, whitespace-separated (e.g. "--weights r2d2.pt" for r2d2)
#   SHARDS        only to rerun task K of an N-task array alone: see render.sbatch
# Writes CACHE/<method>/<fingerprint>/<image hash>.safetensors.
#SBATCH --job-name=ref-extract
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
[ -n "${CACHE:-}" ] || [ -n "${RESULTS:-}" ] || die "RESULTS (or CACHE) must be set"
cache=${CACHE:-$RESULTS/cache}
extractors=()
add() {
    local e
    for e in "${extractors[@]}"; do [ "$e" = "$1" ] && return 0; done
    extractors+=("$1")
}
IFS=, read -r -a methods <<< "${METHODS:-ensemble}"
for m in "${methods[@]}"; do
    case $m in
        *.toml | *.json) say "$m is a method file: eval extracts its features" ;;
        ensemble) add ref; add rord ;;
        *)
            IFS=+ read -r -a parts <<< "$m"
            for p in "${parts[@]}"; do
                case $p in
                    sift | ref | rord | r2d2) add "$p" ;;
                    rord-style) add rord ;;
                    *) die "method $m: no extractor named $p (sift, ref, rord, rord-style, r2d2)" ;;
                esac
            done
            ;;
    esac
done
shard=$(shard_arg)
read -r -a extra <<< "${EXTRACT_ARGS:-}"
for e in "${extractors[@]}"; do
    run "${REF_DATASET:-ref-dataset}" extract --dataset "$DS" --cache "$cache" --method "$e" \
        --shard "$shard" "${extra[@]}"
done
say "END $(now)"
