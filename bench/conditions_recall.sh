#!/usr/bin/env bash
# Recall@1 per yaw angle, with 95 % intervals, for methods under flight-condition presets.
#
# Every preset but `identical` flies the reference under the same conditions (`lit`'s
# reference), so the reference flight is rendered twice (identical, lit) and hard-linked into
# one dataset folder per preset; only the 20-image query flight is rendered per preset. Features
# are cached by image content, so each reference image is extracted once per method.
#
#   bash bench/conditions_recall.sh                      # SIFT on every preset
#   METHODS=sift,ensemble PRESETS="identical revisit" bash bench/conditions_recall.sh
#
# Writes $OUT/<preset>/ (datasets), $OUT/results/<preset>/<method>/recall.{json,csv,md} and
# $OUT/table.md (bench/conditions_table.py).
set -euo pipefail
BIN=${BIN:-target/release/ref-dataset}
OUT=${OUT:-datasets/conditions}
METHODS=${METHODS:-sift}
PRESETS=${PRESETS:-"identical lit time-of-day exposure noise blur jpeg altitude attitude haze mild revisit hard"}
EXTRA=${EXTRA:-}
mkdir -p "$OUT/results"
log() { echo "[$(date +%H:%M:%S)] $*" >&2; }
for base in identical lit; do
  case " $PRESETS " in *" identical "*) ;; *) [ "$base" = identical ] && continue ;; esac
  log "reference flight under $base"
  "$BIN" render --traj brown --conditions "$base" --out "$OUT/base-$base" $EXTRA > /dev/null
done
for p in $PRESETS; do
  base="$OUT/base-lit"; [ "$p" = identical ] && base="$OUT/base-identical"
  ds="$OUT/$p"
  if [ ! -e "$ds/manifest.json" ]; then
    mkdir -p "$ds"
    cp -al "$base/brown" "$ds/brown"
    cp "$base/manifest.json" "$ds/manifest.json"
  fi
  log "$p: query flight"
  "$BIN" render --traj yellow --conditions "$p" --out "$ds" $EXTRA > /dev/null
  log "$p: eval $METHODS"
  start=$(date +%s)
  "$BIN" eval --dataset "$ds" --method "$METHODS" --cache "$OUT/cache" --out "$OUT/results/$p" > "$OUT/results/$p.log"
  log "$p: done in $(( $(date +%s) - start )) s"
done
python3 "$(dirname "$0")/conditions_table.py" "$OUT/results" $PRESETS > "$OUT/table.md"
cat "$OUT/table.md"
