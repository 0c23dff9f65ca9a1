#!/usr/bin/env bash
# Seeds fuzz/corpus/<target>/ from ../shared/assets, ../shared/weights and a tiny dataset this
# tool renders and publishes. The corpora are git-ignored; run this once before fuzzing.
#   bash fuzz/seed.sh [BIN]     (BIN: a built ref-dataset, default target/release/ref-dataset)
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${1:-target/release/ref-dataset}
SHARED=../shared
C=fuzz/corpus
mkdir -p "$C"/{gltf,obj,texture,plan_files,checkpoint,features,manifest,archive,mcap,tileset,hloc}
small() { find "$@" -type f -size -4M 2>/dev/null | sort | head -n 200; }
n=0
for f in $(small "$SHARED/assets/khronos" "$SHARED/assets/gltf_asset_generator" -name '*.glb'); do
  n=$((n+1)); cp "$f" "$C/gltf/seed$n.glb"
done
for f in $(small "$SHARED/assets/gltf_asset_generator" -name '*.gltf'); do
  n=$((n+1)); cp "$f" "$C/gltf/seed$n.gltf"
done
for f in $(small "$SHARED/assets" -name '*.png') $(small "$SHARED/assets" -name '*.jpg' | head -n 20); do
  n=$((n+1)); cp "$f" "$C/texture/seed$n"
done
# OBJ + MTL joined by a zero byte (the obj target's input).
for f in $(find "$SHARED/assets" -name '*.obj' -size -2M | sort | head -n 20); do
  n=$((n+1)); m="${f%.obj}.mtl"
  { cat "$f"; printf '\0'; [ -f "$m" ] && cat "$m"; } > "$C/obj/seed$n"
done
# Trajectories, rigs and conditions: first byte picks the parser (see plan_files.rs).
for f in trajectories/*.json; do n=$((n+1)); { printf '\x00'; cat "$f"; } > "$C/plan_files/seed$n"; done
printf '\x02{"model":{"width":64,"height":48,"fov_x_deg":90},"cameras":[{"yaw_deg":0},{"yaw_deg":45}]}' > "$C/plan_files/rig"
printf '\x05[reference]\nsun_elevation_deg = 40.0\n' > "$C/plan_files/conditions"
for f in $(small "$SHARED/weights"); do n=$((n+1)); head -c 4000000 "$f" > "$C/checkpoint/seed$n"; done
for f in weights/*.safetensors; do n=$((n+1)); cp "$f" "$C/checkpoint/seed$n"; done
# 3D Tiles: tileset.json, a zero byte, one content file it names.
for t in $(find "$SHARED/assets/3dtiles" -name 'tileset.json' | sort | head -n 20); do
  d=$(dirname "$t"); c=$(find "$d" -maxdepth 2 \( -name '*.b3dm' -o -name '*.i3dm' -o -name '*.cmpt' -o -name '*.glb' \) -size -2M | sort | head -n 1)
  n=$((n+1)); { sed 's/"uri" *: *"[^"]*\.\(b3dm\|i3dm\|cmpt\|glb\)"/"uri": "c.b3dm"/' "$t"; printf '\0'; [ -n "$c" ] && cat "$c"; } > "$C/tileset/seed$n"
done
# Our own outputs: a tiny dataset, its features, manifest, archive and MCAP.
T=$(mktemp -d); trap 'rm -rf "$T"' EXIT
"$BIN" render --traj brown --size 32x24 --samples 1 --out "$T/ds" >/dev/null
"$BIN" render --traj yellow --size 32x24 --samples 1 --out "$T/ds" >/dev/null
cp "$T/ds/manifest.json" "$C/manifest/seed"
"$BIN" extract --method sift --top-k 64 --out "$T/f" "$(find "$T/ds/yellow" -name '*.png' | sort | head -n 1)" >/dev/null
for f in "$T"/f/*.safetensors; do cp "$f" "$C/features/"; done
# hloc: a features.h5 of a few images (our writer; h5py's layout is the same groups).
"$BIN" extract --method sift --top-k 16 --out "$T/features.h5" $(find "$T/ds/brown/cam0_yaw0" -name '*.png' | sort | head -n 3) >/dev/null
cp "$T/features.h5" "$C/hloc/seed-features"
"$BIN" publish --dataset "$T/ds" --out "$T/x.tar.zst" --out "$T/x.mcap" >/dev/null
head -c 4000000 "$T/x.tar.zst" > "$C/archive/seed-head"
cp "$T/x.mcap" "$C/mcap/seed" 2>/dev/null || true
ls "$C" | while read -r t; do echo "$t: $(ls "$C/$t" | wc -l) seeds"; done
