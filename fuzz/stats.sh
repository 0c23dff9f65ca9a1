#!/usr/bin/env bash
# Fuzzing so far, per target: libFuzzer's own seconds ("Done N runs in S second(s)", summed
# over fuzz/logs/<target>.log), the CPU seconds fuzz/run.sh measured (user + system, summed
# over fuzz/logs/<target>.cpu; runs before run.sh measured CPU have none) and the runs.
#   bash fuzz/stats.sh
cd "$(dirname "$0")/logs" || exit 1
printf '%-12s %12s %12s %14s\n' target fuzz_s cpu_s runs
for log in *.log; do
  t=${log%.log}
  read -r secs runs < <(grep -o 'Done [0-9]* runs in [0-9]* second' "$log" | awk '{r+=$2; s+=$5} END {print s+0, r+0}')
  cpu=$( [ -f "$t.cpu" ] && awk 'NF==3 {c+=$2+$3} END {printf "%.0f", c}' "$t.cpu" || echo 0)
  printf '%-12s %12s %12s %14s\n' "$t" "$secs" "$cpu" "$runs"
done
