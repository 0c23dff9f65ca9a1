#!/usr/bin/env bash
# Runs every fuzz target for SECONDS each (default 1800: 30 CPU-minutes), JOBS at a time,
# with libFuzzer's 2 GiB RSS limit and a 10 s per-input timeout. Crashes land in
# fuzz/artifacts/<target>/; logs in fuzz/logs/<target>.log (last line: libFuzzer's totals);
# each run's wall, user and system seconds are appended to fuzz/logs/<target>.cpu, which
# `bash fuzz/stats.sh` sums. NICE=19 runs the fuzzers at the lowest priority, so they use only
# what other work leaves idle (their CPU time, not the wall time, is then what counts); a
# starved fuzzer's per-input clock is wall time, so NICE also raises the timeout to 120 s
# (a texture input reported at 10 s under NICE=19 ran in 0.6 s on its own).
#   bash fuzz/seed.sh && bash fuzz/run.sh [SECONDS] [JOBS] [TARGET...]
set -uo pipefail
cd "$(dirname "$0")"
SECONDS_EACH=${1:-1800}
JOBS=${2:-2}
shift 2 2>/dev/null || shift $#
TARGETS=("$@")
[ ${#TARGETS[@]} -eq 0 ] && TARGETS=(gltf obj texture plan_files checkpoint features manifest archive mcap tileset hloc)
mkdir -p logs
cargo +nightly fuzz build -O "${TARGETS[@]/#/}" >/dev/null 2>&1 || cargo +nightly fuzz build -O
max_len() {
  case $1 in
    archive|mcap|checkpoint|tileset|hloc) echo 262144 ;;
    gltf|obj) echo 1048576 ;;
    *) echo 65536 ;;
  esac
}
# mcap 0.26 reserves a record string's declared length (up to 4 GiB of address space, never
# touched) before it fails; the malloc limit is raised above that for its target only.
# libhdf5 (C, Debian 1.10) leaks a few KiB on the error paths of a damaged file; a command
# opens one file, so it cannot accumulate: leak detection is off for the hloc target only. It
# also asks for impossible sizes (realloc of (size_t)-2096) and handles the failure, which
# AddressSanitizer turns into an abort unless told to return null (asan_env below). libhdf5
# also crashes outright on some damaged files (guarded by the child walk of `eval`), so hloc runs
# in fork mode, going on past each crash; fork mode's children take the leak setting from
# ASAN_OPTIONS only.
extra() {
  case $1 in
    mcap) echo "-malloc_limit_mb=4200" ;;
    hloc) echo "-detect_leaks=0 -fork=1 -ignore_crashes=1" ;;
    *) echo "" ;;
  esac
}
asan_env() {
  case $1 in
    hloc) echo "allocator_may_return_null=1:detect_leaks=0" ;;
    *) echo "${ASAN_OPTIONS:-}" ;;
  esac
}
run_one() {
  local t=$1
  mkdir -p "corpus/$t" "artifacts/$t"
  ASAN_OPTIONS="$(asan_env "$t")" /usr/bin/time -a -o "logs/$t.cpu" -f '%e %U %S' nice -n "${NICE:-0}" \
    cargo +nightly fuzz run -O "$t" "corpus/$t" -- -max_total_time="$SECONDS_EACH" -rss_limit_mb=2048 \
    -timeout="$( [ "${NICE:-0}" -gt 0 ] && echo 120 || echo 10 )" -max_len="$(max_len "$t")" -print_final_stats=1 $(extra "$t") >>"logs/$t.log" 2>&1
  echo "$t: exit $? ($(grep -c '' "logs/$t.log") log lines; $(ls "artifacts/$t" | wc -l) artifacts)"
}
export -f run_one max_len extra asan_env
export SECONDS_EACH NICE
printf '%s\n' "${TARGETS[@]}" | xargs -P "$JOBS" -I{} bash -c 'run_one {}'
