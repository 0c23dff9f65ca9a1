#!/usr/bin/env bash
# Submit the whole benchmark to Slurm for one scene, a list of methods and a list of flight
# conditions, as jobs chained with --dependency=afterok:
#
#   render (reference) array ─┐
#   render (query) array ─────┴─> render-merge (reference) ─> render-merge (query)
#       ─> extract array ─> eval array ─> merge
#
# per conditions preset. Prints one line `submitted NAME JOBID` per job and, last, the merge
# job(s): `final merge job: JOBID`. With --wait it blocks (at most --wait-timeout seconds) until
# every merge has ended, prints the state of every job and exits 0 only if all COMPLETED.
#
#   bash deploy/slurm/submit.sh --methods sift,ensemble --conditions revisit \
#       --render-shards 8 --extract-shards 4 --eval-shards 4
#
# Run it from the repository root on the shared filesystem (the jobs run in the directory
# sbatch was called from; ref and rord read weights/ from there). See README.md.
set -euo pipefail

usage() {
    cat <<'EOF'
usage: submit.sh [options]
  --binary PATH          the ref-dataset binary, on the shared filesystem (default: $REF_DATASET,
                         else ref-dataset on PATH, else target/release/ref-dataset)
  --scene SCENE          scene file or city / city:SEED (default city)
  --conditions LIST      flight-conditions presets or files, comma-separated (default revisit)
  --methods LIST         eval methods, comma-separated (default ensemble)
  --reference TRAJ       reference trajectory: brown or a file (default brown)
  --query TRAJ           query trajectory: yellow or a file (default yellow)
  --dataset DIR          dataset folder (default datasets/slurm); with several conditions,
                         DIR/<conditions> per preset
  --results DIR          results folder (default results/<dataset folder name>); with several
                         conditions, DIR/<conditions> per preset
  --cache DIR            feature cache (default RESULTS/cache; shared by the presets)
  --logs DIR             job logs (default RESULTS/logs)
  --render-shards N      render array tasks per trajectory (default 8)
  --extract-shards N     extract array tasks, 0 to leave extraction to eval (default 4)
  --eval-shards N        eval array tasks (default 4)
  --render-args ARGS     more render flags for both trajectories (e.g. "--size 640x480")
  --reference-args ARGS  more render flags for the reference trajectory (e.g. "--cams 8")
  --query-args ARGS      more render flags for the query trajectory
  --extract-args ARGS    more extract flags (e.g. "--weights r2d2.pt")
  --eval-args ARGS       more eval flags, for the shards and the merge (e.g. "--angles 0,90")
  --from STAGE           render (default), extract or eval: skip the stages before it (their
                         outputs must already be there)
  --sbatch-args ARGS     more sbatch flags for every job (e.g. "--partition=cpu --time=2:00:00")
  --wait                 block until the merge job(s) end; exit 0 only if every job COMPLETED
  --wait-timeout S       give up waiting after S seconds (default 86400), exit 1
  --poll S               seconds between checks while waiting (default 5)
  --dry-run              print the sbatch commands instead of submitting
EOF
}

die() { echo "submit.sh: error: $*" >&2; exit 2; }

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
binary=${REF_DATASET:-}
scene=city conditions=revisit methods=ensemble reference=brown query=yellow
dataset=datasets/slurm results="" cache="" logs=""
render_shards=8 extract_shards=4 eval_shards=4
render_args="" reference_args="" query_args="" extract_args="" eval_args="" sbatch_args=""
from=render wait=0 wait_timeout=86400 poll=5 dry_run=0
while [ $# -gt 0 ]; do
    opt=$1
    case $opt in
        -h | --help) usage; exit 0 ;;
        --wait) wait=1; shift; continue ;;
        --dry-run) dry_run=1; shift; continue ;;
    esac
    [ $# -ge 2 ] || die "$opt needs a value (see --help)"
    val=$2
    shift 2
    case $opt in
        --binary) binary=$val ;;
        --scene) scene=$val ;;
        --conditions) conditions=$val ;;
        --methods) methods=$val ;;
        --reference) reference=$val ;;
        --query) query=$val ;;
        --dataset) dataset=$val ;;
        --results) results=$val ;;
        --cache) cache=$val ;;
        --logs) logs=$val ;;
        --render-shards) render_shards=$val ;;
        --extract-shards) extract_shards=$val ;;
        --eval-shards) eval_shards=$val ;;
        --render-args) render_args=$val ;;
        --reference-args) reference_args=$val ;;
        --query-args) query_args=$val ;;
        --extract-args) extract_args=$val ;;
        --eval-args) eval_args=$val ;;
        --from) from=$val ;;
        --sbatch-args) sbatch_args=$val ;;
        --wait-timeout) wait_timeout=$val ;;
        --poll) poll=$val ;;
        *) die "unknown option $opt (see --help)" ;;
    esac
done

is_count() { [[ $1 =~ ^[0-9]+$ ]]; }
for n in "$render_shards" "$eval_shards"; do
    if ! is_count "$n" || [ "$n" -lt 1 ]; then die "shard counts must be whole numbers >= 1, not '$n'"; fi
done
is_count "$extract_shards" || die "--extract-shards must be a whole number, not '$extract_shards'"
is_count "$wait_timeout" || die "--wait-timeout must be whole seconds, not '$wait_timeout'"
case $from in render | extract | eval) ;; *) die "--from must be render, extract or eval, not '$from'" ;; esac
if [ -z "$binary" ]; then
    binary=$(command -v ref-dataset || true)
    [ -n "$binary" ] || binary=target/release/ref-dataset
fi
[ -x "$binary" ] || die "the ref-dataset binary $binary is not there (or not executable): --binary"
binary=$(cd "$(dirname "$binary")" && pwd)/$(basename "$binary")
[ -n "$results" ] || results=results/$(basename "$dataset")
[ "$dry_run" = 1 ] || command -v sbatch > /dev/null || die "sbatch not found: is this a Slurm login node?"
read -r -a sbatch_extra <<< "$sbatch_args"
IFS=, read -r -a condition_list <<< "$conditions"
[ "${#condition_list[@]}" -ge 1 ] || die "--conditions is empty"
# Leftovers in the caller's environment must not reach the jobs (they run with --export=ALL).
unset SHARDS TRAJ CONDITIONS RENDER_ARGS EXTRACT_ARGS EVAL_ARGS METHODS DS RESULTS CACHE

job_id=""
fake_id=1000
# submit NAME DEPENDENCIES ARRAY SCRIPT [VAR=VALUE...]: sets job_id.
submit() {
    local name=$1 dep=$2 array=$3 script=$4
    shift 4
    local args=(--parsable --job-name="$name" --kill-on-invalid-dep=yes --export=ALL)
    [ -z "$dep" ] || args+=(--dependency="afterok:$dep")
    if [ -n "$array" ]; then
        args+=(--array="$array" --output="$logs/%x-%A_%a.out")
    else
        args+=(--output="$logs/%x-%j.out")
    fi
    args+=("${sbatch_extra[@]}" "$here/$script")
    if [ "$dry_run" = 1 ]; then
        fake_id=$((fake_id + 1))
        job_id=$fake_id
        printf 'env'; printf ' %q' "$@"; printf ' sbatch'; printf ' %q' "${args[@]}"; echo
    else
        job_id=$(env "$@" sbatch "${args[@]}") || die "sbatch of $name failed"
        job_id=${job_id%%;*}
    fi
    echo "submitted $name $job_id"
    all_jobs+=("$job_id")
}

[ -n "$logs" ] || logs=$results/logs
all_jobs=()
merges=()
for c in "${condition_list[@]}"; do
    ds=$dataset res=$results suffix=""
    if [ "${#condition_list[@]}" -gt 1 ]; then
        cname=$(basename "$c")
        cname=${cname%.*}
        ds=$dataset/$cname res=$results/$cname suffix=-$cname
    fi
    cch=${cache:-$results/cache}
    if [ "$dry_run" = 0 ]; then
        mkdir -p "$ds" "$res" "$cch" "$logs"
    fi
    common=(REF_DATASET="$binary" DS="$ds" SCENE="$scene" CONDITIONS="$c")
    dep=""
    if [ "$from" = render ]; then
        submit "ref-render-ref$suffix" "" "0-$((render_shards - 1))" render.sbatch "${common[@]}" \
            TRAJ="$reference" RENDER_ARGS="$render_args $reference_args"
        r1=$job_id
        submit "ref-render-query$suffix" "" "0-$((render_shards - 1))" render.sbatch "${common[@]}" \
            TRAJ="$query" RENDER_ARGS="$render_args $query_args"
        r2=$job_id
        submit "ref-render-merge-ref$suffix" "$r1:$r2" "" render-merge.sbatch "${common[@]}" \
            TRAJ="$reference" RENDER_ARGS="$render_args $reference_args"
        submit "ref-render-merge-query$suffix" "$job_id" "" render-merge.sbatch "${common[@]}" \
            TRAJ="$query" RENDER_ARGS="$render_args $query_args"
        dep=$job_id
    fi
    evalenv=(REF_DATASET="$binary" DS="$ds" RESULTS="$res" CACHE="$cch" METHODS="$methods")
    if [ "$from" != eval ] && [ "$extract_shards" -ge 1 ]; then
        submit "ref-extract$suffix" "$dep" "0-$((extract_shards - 1))" extract.sbatch "${evalenv[@]}" \
            EXTRACT_ARGS="$extract_args"
        dep=$job_id
    fi
    submit "ref-eval$suffix" "$dep" "0-$((eval_shards - 1))" eval.sbatch "${evalenv[@]}" EVAL_ARGS="$eval_args"
    submit "ref-merge$suffix" "$job_id" "" merge.sbatch "${evalenv[@]}" EVAL_ARGS="$eval_args"
    merges+=("$job_id")
    echo "final merge job: $job_id ($res)"
done
echo "logs: $logs"

[ "$wait" = 1 ] && [ "$dry_run" = 0 ] || exit 0

# The state of a job (every task of an array), one "JOBID STATE EXITCODE NAME" line per task.
job_states() {
    scontrol show job -o "$1" 2> /dev/null | awk '{
        id = ""; st = ""; ex = ""; nm = ""
        for (i = 1; i <= NF; i++) {
            split($i, kv, "=")
            if (kv[1] == "JobId") id = kv[2]
            else if (kv[1] == "ArrayJobId") aj = kv[2]
            else if (kv[1] == "ArrayTaskId") id = aj "_" kv[2]
            else if (kv[1] == "JobState") st = kv[2]
            else if (kv[1] == "ExitCode") ex = kv[2]
            else if (kv[1] == "JobName") nm = kv[2]
        }
        print id, st, ex, nm
    }'
}
terminal() {
    case $1 in
        COMPLETED | FAILED | CANCELLED | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY | PREEMPTED | BOOT_FAIL | DEADLINE) return 0 ;;
        *) return 1 ;;
    esac
}
deadline=$((SECONDS + wait_timeout))
echo "waiting for merge job(s) ${merges[*]} (at most $wait_timeout s)"
while :; do
    pending=0
    for m in "${merges[@]}"; do
        if ! out=$(scontrol show job -o "$m" 2>&1); then
            # A job past MinJobAge is gone (it has ended); any other error (slurmctld busy or
            # restarting) is asked again.
            [[ $out == *"Invalid job id"* ]] && continue
            pending=1
            continue
        fi
        st=$(job_states "$m" | awk 'NR == 1 { print $2 }')
        terminal "${st:-PENDING}" || pending=1
    done
    [ "$pending" = 1 ] || break
    if [ "$SECONDS" -ge "$deadline" ]; then
        echo "submit.sh: error: the merge job(s) ${merges[*]} did not end within $wait_timeout s" >&2
        squeue || true
        exit 1
    fi
    sleep "$poll"
done
ok=1
echo "job states (JOBID STATE EXITCODE NAME):"
for j in "${all_jobs[@]}"; do
    states=$(job_states "$j")
    [ -n "$states" ] || states="$j UNKNOWN - (no longer known to slurmctld)"
    echo "  ${states//$'\n'/$'\n'  }"
    echo "$states" | awk '$2 != "COMPLETED" { bad = 1 } END { exit bad }' || ok=0
done
if [ "$ok" = 1 ]; then
    echo "all jobs COMPLETED"
else
    echo "submit.sh: error: not every job COMPLETED; logs in $logs" >&2
    exit 1
fi
