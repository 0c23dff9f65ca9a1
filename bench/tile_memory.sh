#!/usr/bin/env bash
# Peak memory and time of rendering a full brown trajectory over a city of 64 tiles with
# 4096^2 textures, streamed (the default --tile-memory 2048) against merged (--tile-memory all),
# and the check that both datasets are byte-identical.
#
#   bash bench/tile_memory.sh                   # GRID=8 (64 tiles), 4096 px, 100k triangles each
#   GRID=4 TEXTURE_PX=2048 bash bench/tile_memory.sh
#
# Writes $OUT/city (the tiles, made once), $OUT/plans, $OUT/ds-<memory> and $OUT/report.md.
set -euo pipefail
BIN=${BIN:-target/release/ref-dataset}
OUT=${OUT:-datasets/tile-memory}
GRID=${GRID:-8}
TEXTURE_PX=${TEXTURE_PX:-4096}
TRIANGLES=${TRIANGLES:-100000}
SIZE=${SIZE:-640x480}
MEMORIES=${MEMORIES:-"2048 all"}
mkdir -p "$OUT"
log() { echo "[$(date +%H:%M:%S)] $*" >&2; }
city="$OUT/city"
if [ ! -d "$city" ]; then
  log "generating $((GRID * GRID)) tiles"
  "$BIN" scene synth --kind tile --grid "$GRID" --texture-px "$TEXTURE_PX" --triangles "$TRIANGLES" \
    --jpeg 90 --out "$city"
fi
du -sh "$city" >&2
measure() { # label, command...: appends "label | wall s | peak RSS MiB" to the report
  local label=$1; shift
  /usr/bin/time -f "%e %M" -o "$OUT/time.txt" "$@" > "$OUT/$label.out"
  read -r wall kib < "$OUT/time.txt"
  echo "| $label | $wall | $((kib / 1024)) |" >> "$OUT/report.md"
  log "$label: $wall s, $((kib / 1024)) MiB"
}
echo "| run | wall s | peak RSS MiB |" > "$OUT/report.md"
echo "|---|---:|---:|" >> "$OUT/report.md"
rm -rf "$OUT/plans"
measure "plan (--tile-memory 2048)" "$BIN" traj plan --scene "$city" --out-dir "$OUT/plans" --altitude-m 60
for m in $MEMORIES; do
  rm -rf "$OUT/ds-$m"
  measure "render brown (--tile-memory $m)" "$BIN" render --scene "$city" --traj "$OUT/plans/brown.json" \
    --size "$SIZE" --out "$OUT/ds-$m" --tile-memory "$m"
  grep -h "tiles streamed" "$OUT/render brown (--tile-memory $m).out" >&2 || true
done
set -- $MEMORIES
if [ $# -ge 2 ]; then
  if diff -r -x '.*' "$OUT/ds-$1" "$OUT/ds-$2" > /dev/null; then
    echo "datasets ds-$1 and ds-$2 are byte-identical" | tee -a "$OUT/report.md" >&2
  else
    echo "datasets ds-$1 and ds-$2 DIFFER" | tee -a "$OUT/report.md" >&2
    exit 1
  fi
fi
cat "$OUT/report.md"
