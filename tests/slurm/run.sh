#!/usr/bin/env bash
# The Slurm workflow (deploy/slurm/) on a real single-node Slurm cluster started here.
#
#   REF_DATASET=target/debug/ref-dataset bash tests/slurm/run.sh
#
# As root: installs Debian's slurm-wlm and munge when missing, starts munged, slurmctld and
# slurmd with a generated configuration under a temporary folder (no cgroups: proctrack/
# linuxproc, task/none; nothing of the machine's own Slurm or munge configuration is used but
# /etc/munge/munge.key, created when missing), then on a tiny dataset (procedural city, 20
# reference poses x 2 cameras, 4 queries, 160x120, conditions identical, SIFT):
#   a. submits the whole benchmark (deploy/slurm/submit.sh --wait: 4 render shards per
#      trajectory, 2 extract, 2 eval shards), checks every job COMPLETED, the dataset against
#      an unsharded render and `ref-dataset verify`, and the merged results byte for byte
#      against an unsharded `ref-dataset eval` run outside Slurm;
#   b. cancels one eval array task while it runs, checks a merge without it fails naming the
#      missing shard, reruns just that task (sbatch --array=K with SHARDS=N) and merges again,
#      and checks that a rerun without SHARDS (shard 0 of 1) makes the merge fail;
#   c. renders into a full disk (a 200 KiB tmpfs) and expects the job FAILED with a clean
#      error in its log, not a panic;
#   d. times the eval (+ merge) with 1, 2 and 4 array tasks against a DAG of no-op tasks of the
#      same shape, printed as a table (and written to $REF_SLURM_TIMINGS when set).
# Every wait is bounded; on failure it prints the job states and the Slurm and job logs. The
# daemons, jobs, mount and temporary folder are removed on exit (REF_SLURM_KEEP=1 keeps the
# folder; REF_SLURM_STEPS=ac, say, runs only those parts: b and d need a). Where it cannot run
# (not root; no Slurm and no apt-get) it prints "slurm test skipped: REASON" and exits 0, or 1
# when REF_REQUIRE_SLURM=1. The binary (REF_DATASET, default target/debug/ref-dataset in the
# repository) is copied first: a rebuild does not swap it under a running job.
set -euo pipefail
caller=$PWD
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
repo=$PWD
export PATH="$PATH:/usr/sbin:/sbin"

log() { echo "[slurm-test $(date +%H:%M:%S)] $*"; }
skip() {
    if [ "${REF_REQUIRE_SLURM:-0}" = 1 ]; then
        echo "slurm test FAILED: cannot run it: $* (REF_REQUIRE_SLURM=1)" >&2
        exit 1
    fi
    echo "slurm test skipped: $*"
    exit 0
}

# ---------------------------------------------------------------------------------------------
# Can it run here?
[ "$(id -u)" = 0 ] || skip "not root (it starts slurmctld, slurmd and munged)"
slurm_tools=(sbatch squeue scontrol scancel sinfo slurmctld slurmd munged munge unmunge)
missing_tools() {
    local t
    for t in "${slurm_tools[@]}"; do command -v "$t" > /dev/null || echo "$t"; done
}
if [ -n "$(missing_tools)" ]; then
    command -v apt-get > /dev/null || skip "no Slurm ($(missing_tools | tr '\n' ' ')missing) and no apt-get"
    log "installing slurm-wlm and munge (apt-get)"
    apt_log=$(mktemp /tmp/ref-slurm-apt.XXXXXX)
    if ! { timeout 300 apt-get update && DEBIAN_FRONTEND=noninteractive timeout 600 apt-get install -y \
        --no-install-recommends slurm-wlm munge; } > "$apt_log" 2>&1; then
        tail -n 30 "$apt_log" >&2
        rm -f "$apt_log"
        skip "apt-get install slurm-wlm munge failed"
    fi
    rm -f "$apt_log"
    [ -z "$(missing_tools)" ] || skip "still missing after apt-get: $(missing_tools | tr '\n' ' ')"
fi
id munge > /dev/null 2>&1 || skip "no munge user (the munge package creates it)"

bin_src=${REF_DATASET:-$repo/target/debug/ref-dataset}
[[ $bin_src == /* ]] || bin_src=$caller/$bin_src
if [ ! -x "$bin_src" ]; then
    echo "slurm test FAILED: the ref-dataset binary $bin_src is not there: build it (cargo build) or set REF_DATASET" >&2
    exit 1
fi

# ---------------------------------------------------------------------------------------------
# The cluster, under a temporary folder.
T=$(mktemp -d /tmp/ref-slurm.XXXXXX)
chmod 755 "$T"
W=$T/work     # datasets, results; the jobs' working directory
L=$T/slurm    # the daemons' state, spool and logs
JL=$T/logs    # job logs
mkdir -p "$W" "$L/state" "$L/spool" "$JL" "$T/bin" "$T/munge"
chown munge:munge "$T/munge"
chmod 755 "$T/munge" # munged wants its socket folder searchable by all
full_mnt=$T/full
started_ctld=0
failed=0

dump_logs() {
    echo "==== squeue" >&2
    squeue >&2 2> /dev/null || true
    echo "==== scontrol show job (every job known to slurmctld)" >&2
    scontrol show job -o 2> /dev/null | awk '{
        out = ""
        for (i = 1; i <= NF; i++) {
            split($i, kv, "=")
            if (kv[1] ~ /^(JobId|ArrayTaskId|JobName|JobState|Reason|ExitCode|Dependency|RunTime|StdOut)$/) out = out " " $i
        }
        print substr(out, 2)
    }' >&2 || true
    local f
    for f in "$L/slurmctld.log" "$L/slurmd.log" "$T/munge/munged.log"; do
        [ -f "$f" ] || continue
        echo "==== $f (last 60 lines)" >&2
        tail -n 60 "$f" >&2
    done
    for f in "$JL"/*.out "$W"/logs/*.out "$W"/*/logs/*.out; do
        [ -f "$f" ] || continue
        echo "==== job log $f" >&2
        tail -n 40 "$f" >&2
    done
}
fail() {
    echo "slurm test FAILED: $*" >&2
    # In a command substitution, the script itself fails next and prints the logs.
    [ "$BASHPID" != "$$" ] || { failed=1; dump_logs; }
    exit 1
}
pid_of() { [ -s "$1" ] && cat "$1"; }
stop_pid() { # PIDFILE NAME: TERM, up to 10 s, then KILL
    local pid i
    pid=$(pid_of "$1") || return 0
    kill "$pid" 2> /dev/null || return 0
    for i in $(seq 1 20); do
        kill -0 "$pid" 2> /dev/null || return 0
        sleep 0.5
    done
    echo "slurm test: $2 (pid $pid) did not stop on SIGTERM: SIGKILL" >&2
    kill -9 "$pid" 2> /dev/null || true
}
child=""
# Runs a long command in the background and waits for it: bash runs a trap only once the
# foreground command has ended, but interrupts `wait` at once.
fg_run() {
    local rc=0
    "$@" &
    child=$!
    wait "$child" || rc=$?
    child=""
    return "$rc"
}
exec 3>&1 4>&2 # the script's own output, for cleanup (a trap runs with the redirections of the command it interrupted)
cleanup() {
    local rc=$?
    set +e
    trap - EXIT INT TERM
    exec 1>&3 2>&4
    if [ -n "$child" ]; then
        kill "$child" 2> /dev/null
        wait "$child" 2> /dev/null
    fi
    if [ "$rc" != 0 ] && [ "$failed" = 0 ]; then
        case $rc in
            130 | 143) echo "slurm test FAILED: interrupted (exit status $rc)" >&2 ;;
            *) echo "slurm test FAILED (exit status $rc)" >&2 ;;
        esac
        dump_logs
    fi
    if [ "$started_ctld" = 1 ]; then
        local ids
        ids=$(squeue -h -o %A 2> /dev/null | sort -u)
        if [ -n "$ids" ]; then
            # shellcheck disable=SC2086 # one id a word
            scancel $ids 2> /dev/null
            # shellcheck disable=SC2016 # expanded by that bash
            timeout 30 bash -c 'while [ -n "$(squeue -h 2> /dev/null)" ]; do sleep 1; done'
        fi
    fi
    stop_pid "$L/slurmd.pid" slurmd
    stop_pid "$L/slurmctld.pid" slurmctld
    stop_pid "$T/munge/munged.pid" munged
    if mountpoint -q "$full_mnt" 2> /dev/null; then umount "$full_mnt" || umount -l "$full_mnt"; fi
    if [ "${REF_SLURM_KEEP:-0}" = 1 ]; then
        echo "slurm test: kept $T (REF_SLURM_KEEP=1)"
    else
        rm -rf "$T"
    fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

cp "$bin_src" "$T/bin/ref-dataset" # a rebuild must not swap the binary under a running job
BIN=$T/bin/ref-dataset
"$BIN" --version > /dev/null || fail "$bin_src --version failed"

if [ ! -s /etc/munge/munge.key ]; then
    log "creating /etc/munge/munge.key"
    mkdir -p /etc/munge
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    chown munge:munge /etc/munge /etc/munge/munge.key
    chmod 700 /etc/munge
    chmod 400 /etc/munge/munge.key
fi
sock=$T/munge/munge.socket
runuser -u munge -- munged --socket="$sock" --pid-file="$T/munge/munged.pid" \
    --log-file="$T/munge/munged.log" --seed-file="$T/munge/munged.seed" ||
    fail "munged did not start"
munge -n -S "$sock" | unmunge -S "$sock" > /dev/null || fail "munge cannot encode and decode a credential"

free_port() { # the first of the given TCP ports nothing listens on
    local p
    for p in "$@"; do
        if ! command -v ss > /dev/null || [ -z "$(ss -Hltn "sport = :$p" 2> /dev/null)" ]; then
            echo "$p"
            return 0
        fi
    done
    return 1
}
ctld_port=$(free_port 6817 16817 26817 36817) || fail "no free port for slurmctld"
slurmd_port=$(free_port 6818 16818 26818 36818) || fail "no free port for slurmd"
node_line=$(slurmd -C | head -n 1) # NodeName=<host> CPUs=... RealMemory=...
node=$(echo "$node_line" | sed -n 's/^NodeName=\([^ ]*\).*/\1/p')
[ -n "$node" ] || fail "slurmd -C printed no NodeName: $node_line"
export SLURM_CONF=$L/slurm.conf
cat > "$SLURM_CONF" << EOF
ClusterName=reftest
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
AuthType=auth/munge
AuthInfo=socket=$sock
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SlurmUser=root
SlurmdUser=root
ReturnToService=2
MpiDefault=none
MinJobAge=3600
KillWait=5
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
JobAcctGatherType=jobacct_gather/none
StateSaveLocation=$L/state
SlurmdSpoolDir=$L/spool
SlurmctldPidFile=$L/slurmctld.pid
SlurmdPidFile=$L/slurmd.pid
SlurmctldLogFile=$L/slurmctld.log
SlurmdLogFile=$L/slurmd.log
$node_line NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=main Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF
log "starting slurmctld (port $ctld_port) and slurmd (port $slurmd_port) for node $node"
started_ctld=1
slurmctld -f "$SLURM_CONF" || fail "slurmctld did not start"
slurmd -f "$SLURM_CONF" || fail "slurmd did not start"
timeout 60 bash -c 'until sinfo -h -N -o %T 2> /dev/null | grep -qx idle; do sleep 1; done' ||
    fail "the node did not become idle within 60 s ($(sinfo -h -N -o '%T %E' 2>&1))"
log "cluster up: $(sinfo -h -o '%P %a %D %T %N')"
cd "$W"

# ---------------------------------------------------------------------------------------------
# Job helpers.

# "ID STATE EXITCODE NAME" per task of the given jobs (array tasks as ARRAYID_TASK).
job_states() {
    local j
    for j in "$@"; do
        scontrol show job -o "$j" 2> /dev/null | awk '{
            id = ""; aj = ""; st = ""; ex = ""; nm = ""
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
    done
}
is_terminal() { [[ $1 =~ ^(COMPLETED|FAILED|CANCELLED|TIMEOUT|NODE_FAIL|OUT_OF_MEMORY|PREEMPTED|BOOT_FAIL|DEADLINE)$ ]]; }
# wait_jobs SECONDS ID...: until every task of the jobs has ended.
wait_jobs() {
    local limit=$1 deadline=$((SECONDS + $1)) st
    shift
    while :; do
        st=$(job_states "$@" | awk '{ print $2 }' | sort -u)
        local open=0 s
        [ -n "$st" ] || open=1 # slurmctld did not answer: ask again
        for s in $st; do is_terminal "$s" || open=1; done
        [ "$open" = 1 ] || return 0
        [ "$SECONDS" -lt "$deadline" ] || fail "jobs $* not ended within $limit s: $(job_states "$@" | tr '\n' ';')"
        sleep 0.5
    done
}
# expect_state STATE ID...: every task of the jobs is in STATE.
expect_state() {
    local want=$1 bad
    shift
    bad=$(job_states "$@" | awk -v w="$want" '$2 != w')
    [ -z "$bad" ] || fail "expected every task of jobs $* $want, got: $(echo "$bad" | tr '\n' ';')"
}
# sb NAME [sbatch args...] SCRIPT: submit (from $W, environment exported) and print the job id.
sb() {
    local name=$1 out pattern=$JL/%x-%j.out a
    shift
    for a in "$@"; do [[ $a != --array=* ]] || pattern=$JL/%x-%A_%a.out; done
    out=$(sbatch --parsable --export=ALL --job-name="$name" --output="$pattern" "$@") ||
        fail "sbatch $name failed"
    echo "${out%%;*}"
}
log_of() { ls "$JL/$1-$2_"*.out "$JL/$1-$2.out" 2> /dev/null || true; } # NAME JOBID[_TASK]
same_results() { # DIR_A DIR_B METHOD: the merged files byte for byte
    local f
    for f in "$3/recall.json" "$3/recall.csv" "$3/recall.md" recall_vs_angle.png; do
        [ -f "$1/$f" ] || fail "$1/$f was not written"
        cmp "$1/$f" "$2/$f" || fail "$1/$f differs from the unsharded $2/$f"
    done
}
epoch() { date +%s.%N; }
secs() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }

# ---------------------------------------------------------------------------------------------
log "0. trivial array job"
# shellcheck disable=SC2016 # expanded by the job
j=$(sb ref-trivial --array=0-3 --wrap 'echo "task $SLURM_ARRAY_TASK_ID of $SLURM_ARRAY_TASK_COUNT"')
wait_jobs 60 "$j"
expect_state COMPLETED "$j"
grep -q "task 3 of 4" "$JL/ref-trivial-${j}_3.out" || fail "array task 3 did not see its environment"

# ---------------------------------------------------------------------------------------------
steps=${REF_SLURM_STEPS:-abcd}
want() { [[ $steps == *$1* ]]; }
if { want b || want d; } && ! want a; then fail "REF_SLURM_STEPS=$steps: b and d need a"; fi
# 20 reference poses (4 queries must be 5 reference poses apart) x 2 cameras.
"$BIN" traj plan --scene city --out-dir "$W/trajs" --reference-positions 20 --query-positions 4 > /dev/null ||
    fail "traj plan failed"
DS=$W/ds
RES=$W/results
render_args=(--size 160x120)
eval_args=(--angles "0,15") # brown is rendered with 2 cameras (yaws 0 and 15)

if want a; then
    log "a. the benchmark: submit.sh --wait (render 4+4 shards, extract 2, eval 2, merge)"
    t0=$(epoch)
    fg_run timeout 300 bash "$repo/deploy/slurm/submit.sh" --binary "$BIN" --scene city --conditions identical \
        --methods sift --reference "$W/trajs/brown.json" --query "$W/trajs/yellow.json" \
        --dataset "$DS" --results "$RES" --render-args "${render_args[*]}" --reference-args "--cams 2" \
        --eval-args "${eval_args[*]}" --render-shards 4 --extract-shards 2 --eval-shards 2 \
        --wait --wait-timeout 240 --poll 1 > "$T/submit-a.txt" 2>&1 || {
        cat "$T/submit-a.txt" >&2
        fail "submit.sh --wait did not succeed"
    }
    t1=$(epoch)
    cat "$T/submit-a.txt"
    mapfile -t ids < <(awk '$1 == "submitted" { print $3 }' "$T/submit-a.txt")
    [ "${#ids[@]}" = 7 ] || fail "submit.sh submitted ${#ids[@]} jobs, not 7"
    expect_state COMPLETED "${ids[@]}"
    log "every job COMPLETED, $(secs "$t0" "$t1") s from submit to the end of --wait"

    [ -f "$DS/manifest.json" ] || fail "$DS/manifest.json was not written"
    [ -f "$DS/yellow/ground_truth.json" ] || fail "$DS/yellow/ground_truth.json was not written"
    "$BIN" verify "$DS" || fail "ref-dataset verify $DS failed"
    log "unsharded render outside Slurm, to compare"
    "$BIN" render --traj "$W/trajs/brown.json" --cams 2 "${render_args[@]}" --conditions identical --out "$W/ds-unsharded" > /dev/null
    "$BIN" render --traj "$W/trajs/yellow.json" "${render_args[@]}" --conditions identical --out "$W/ds-unsharded" > /dev/null
    cmp "$DS/manifest.json" "$W/ds-unsharded/manifest.json" || fail "the merged manifest differs from the unsharded render's"
    cmp "$DS/yellow/ground_truth.json" "$W/ds-unsharded/yellow/ground_truth.json" || fail "the ground truth differs from the unsharded render's"
    for i in 0 1; do
        [ -f "$RES/sift/shards/part.${i}of2.json" ] || fail "$RES/sift/shards/part.${i}of2.json was not written"
    done
    [ -n "$(find "$RES/cache" -name '*.safetensors' -print -quit)" ] || fail "extract wrote no features into $RES/cache"
    log "unsharded eval outside Slurm, to compare"
    "$BIN" eval --dataset "$DS" --out "$W/results-unsharded" --method sift "${eval_args[@]}" > "$T/eval-unsharded.txt" 2>&1 ||
        { cat "$T/eval-unsharded.txt" >&2; fail "the unsharded eval failed"; }
    same_results "$RES" "$W/results-unsharded" sift
    log "a. ok: dataset = unsharded render, results = unsharded eval, byte for byte"
fi

# ---------------------------------------------------------------------------------------------
if want b; then
    log "b. a cancelled eval task, a merge without it, its rerun (sbatch --array=1)"
    # Task 1 stalls, while $T/stall exists, before it runs ref-dataset: it is cancelled RUNNING.
    cat > "$T/bin/stalling-ref-dataset" << EOF
#!/bin/sh
if [ "\${SLURM_ARRAY_TASK_ID:-}" = 1 ] && [ -e "$T/stall" ]; then
    echo "stalling (the test cancels this task)"
    touch "$T/stalled"
    exec sleep 600
fi
exec "$BIN" "\$@"
EOF
    chmod +x "$T/bin/stalling-ref-dataset"
    touch "$T/stall"
    RESB=$W/results-b
    export DS RESULTS=$RESB CACHE=$RES/cache METHODS=sift EVAL_ARGS="${eval_args[*]}"
    je=$(REF_DATASET=$T/bin/stalling-ref-dataset sb ref-eval-b --array=0-1 "$repo/deploy/slurm/eval.sbatch")
    deadline=$((SECONDS + 60))
    until [ -e "$T/stalled" ] && [ "$(job_states "${je}_1" | awk '{ print $2 }')" = RUNNING ]; do
        [ "$SECONDS" -lt "$deadline" ] || fail "eval task ${je}_1 did not start within 60 s"
        sleep 0.2
    done
    scancel "${je}_1"
    wait_jobs 60 "$je"
    expect_state COMPLETED "${je}_0"
    expect_state CANCELLED "${je}_1"
    [ -f "$RESB/sift/shards/part.0of2.json" ] || fail "task 0 wrote no $RESB/sift/shards/part.0of2.json"
    [ ! -e "$RESB/sift/shards/part.1of2.json" ] || fail "the cancelled task left part.1of2.json"
    log "task ${je}_1 cancelled while RUNNING; a merge now must fail naming the missing shard"
    jm=$(REF_DATASET=$BIN sb ref-merge-b "$repo/deploy/slurm/merge.sbatch")
    wait_jobs 60 "$jm"
    expect_state FAILED "$jm"
    mlog=$(log_of ref-merge-b "$jm")
    grep -v '^ref-slurm:' "$mlog" | grep -Eiq '(part\.1of2|shard 1\b|1/2|1 of 2)' ||
        fail "the failed merge's log does not name the missing shard 1 of 2: $(cat "$mlog")"
    ! grep -q panicked "$mlog" || fail "the merge panicked: $(cat "$mlog")"
    log "merge without shard 1 FAILED: $(grep -v '^ref-slurm:' "$mlog" | grep -Ei 'error|missing' | head -n 1)"
    rm -f "$T/stall"
    jr=$(REF_DATASET=$BIN SHARDS=2 sb ref-eval-b-rerun --array=1 "$repo/deploy/slurm/eval.sbatch")
    wait_jobs 60 "$jr"
    expect_state COMPLETED "$jr"
    [ -f "$RESB/sift/shards/part.1of2.json" ] || fail "the rerun of task 1 wrote no part.1of2.json"
    jm2=$(REF_DATASET=$BIN sb ref-merge-b2 "$repo/deploy/slurm/merge.sbatch")
    wait_jobs 60 "$jm2"
    expect_state COMPLETED "$jm2"
    same_results "$RESB" "$W/results-unsharded" sift
    # The pitfall SHARDS avoids: alone, `sbatch --array=1` makes `--shard auto` shard 0 of 1 (a
    # whole run, part.0of1.json), and the merge must refuse the mixed shard counts.
    jw=$(REF_DATASET=$BIN sb ref-eval-b-alone --array=1 "$repo/deploy/slurm/eval.sbatch")
    wait_jobs 60 "$jw"
    expect_state COMPLETED "$jw"
    [ -f "$RESB/sift/shards/part.0of1.json" ] || fail "sbatch --array=1 without SHARDS wrote no part.0of1.json"
    jm3=$(REF_DATASET=$BIN sb ref-merge-b3 "$repo/deploy/slurm/merge.sbatch")
    wait_jobs 60 "$jm3"
    expect_state FAILED "$jm3"
    mlog=$(log_of ref-merge-b3 "$jm3")
    grep -v '^ref-slurm:' "$mlog" | grep -Eiq '0/1|0of1' ||
        fail "the merge of mixed shard counts does not name the stray part 0/1: $(cat "$mlog")"
    ! grep -q panicked "$mlog" || fail "the merge panicked: $(cat "$mlog")"
    log "merge with a stray part.0of1.json FAILED: $(grep -v '^ref-slurm:' "$mlog" | grep -i error | head -n 1)"
    export -n DS RESULTS CACHE METHODS EVAL_ARGS
    log "b. ok: rerun of the cancelled task + merge = unsharded eval, byte for byte"
fi

# ---------------------------------------------------------------------------------------------
if want c; then
    log "c. disk full: render into a 200 KiB tmpfs"
    mkdir -p "$full_mnt"
    if mount -t tmpfs -o size=200k tmpfs "$full_mnt"; then
        jf=$(REF_DATASET=$BIN DS=$full_mnt/ds TRAJ=$W/trajs/brown.json CONDITIONS=identical \
            RENDER_ARGS="--cams 2 ${render_args[*]}" sb ref-render-full --array=0-0 "$repo/deploy/slurm/render.sbatch")
        wait_jobs 120 "$jf"
        expect_state FAILED "$jf"
        flog=$(log_of ref-render-full "$jf")
        grep -v '^ref-slurm:' "$flog" | grep -iq 'no space left' ||
            fail "the disk-full render's log has no clean 'No space left' error: $(cat "$flog")"
        ! grep -q panicked "$flog" || fail "the disk-full render panicked: $(cat "$flog")"
        log "c. ok: job FAILED: $(grep -v '^ref-slurm:' "$flog" | grep -i 'no space left' | head -n 1)"
        umount "$full_mnt"
    else
        [ "${REF_REQUIRE_SLURM:-0}" != 1 ] || fail "cannot mount a tmpfs for the disk-full check"
        log "c. skipped: cannot mount a tmpfs here"
    fi
fi

# ---------------------------------------------------------------------------------------------
if want d; then
    log "d. timings: eval + merge with 1, 2 and 4 array tasks, and no-op DAGs of the same shape"
    cli_of() { grep -h 'cli_seconds=' "$@" | sed 's/.*cli_seconds=\([0-9.]*\).*/\1/'; }
    end_of() { grep -h '^ref-slurm: END ' "$1" | awk '{ print $3 }'; }
    rows=()
    for n in 1 2 4; do
        r=$W/results-t$n
        t0=$(epoch)
        fg_run timeout 200 bash "$repo/deploy/slurm/submit.sh" --binary "$BIN" --from eval --methods sift \
            --dataset "$DS" --results "$r" --cache "$RES/cache" --eval-args "${eval_args[*]}" \
            --eval-shards "$n" --logs "$JL" --wait --wait-timeout 180 --poll 1 > "$T/submit-t$n.txt" 2>&1 || {
            cat "$T/submit-t$n.txt" >&2
            fail "submit.sh --from eval --eval-shards $n failed"
        }
        ev=$(awk '$1 == "submitted" && $2 == "ref-eval" { print $3 }' "$T/submit-t$n.txt")
        mg=$(awk '$1 == "submitted" && $2 == "ref-merge" { print $3 }' "$T/submit-t$n.txt")
        expect_state COMPLETED "$ev" "$mg"
        same_results "$r" "$W/results-unsharded" sift
        mapfile -t evlogs < <(log_of ref-eval "$ev")
        [ "${#evlogs[@]}" = "$n" ] || fail "expected $n eval logs of job $ev, found ${#evlogs[@]}"
        mlog=$(log_of ref-merge "$mg")
        wall=$(secs "$t0" "$(end_of "$mlog")")
        ev_max=$(cli_of "${evlogs[@]}" | sort -g | tail -n 1)
        ev_sum=$(cli_of "${evlogs[@]}" | awk '{ s += $1 } END { print s }')
        mg_cli=$(cli_of "$mlog")
        # The same DAG with no work: n no-op array tasks, then a no-op job after them.
        t0=$(epoch)
        jn=$(sb ref-noop --array=0-$((n - 1)) --wrap true)
        # shellcheck disable=SC2016 # expanded by the job
        jd=$(sb ref-noop-after --dependency="afterok:$jn" --wrap 'echo "END $(date +%s.%N)"')
        wait_jobs 120 "$jn" "$jd"
        expect_state COMPLETED "$jn" "$jd"
        noop=$(secs "$t0" "$(awk '$1 == "END" { print $2 }' "$(log_of ref-noop-after "$jd")")")
        rows+=("$(printf '| %d | %.1f | %.2f | %.2f | %.2f | %.1f | %.1f |' "$n" "$wall" "$ev_max" "$ev_sum" \
            "$mg_cli" "$(awk -v w="$wall" -v e="$ev_max" -v m="$mg_cli" 'BEGIN { print w - e - m }')" "$noop")")
    done
    table=$(
        echo "Slurm eval timings ($(nproc) cores, $node; 4 queries x 20 references x 2 angles, SIFT; seconds)"
        echo
        echo "| eval tasks | submit -> merge end | longest eval task (CLI) | eval tasks (CLI, sum) | merge (CLI) | overhead (wall - longest - merge) | no-op DAG wall |"
        echo "|---:|---:|---:|---:|---:|---:|---:|"
        printf '%s\n' "${rows[@]}"
    )
    echo
    echo "$table"
    echo
    if [ -n "${REF_SLURM_TIMINGS:-}" ]; then
        echo "$table" > "$REF_SLURM_TIMINGS"
        log "timings written to $REF_SLURM_TIMINGS"
    fi
fi
log "slurm test passed"
