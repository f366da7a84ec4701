#!/usr/bin/env bash
# Issue 47 item 2: the building training packs, real and rendered, into WORK (default ../b47).
#   VAL=../val scripts/make_building_packs.sh     # after scripts/make_building_sets.sh; ~8 min on 2 cores
# lund_train.safetensors: lund's COLMAP-SIFT reconstruction (undistorted, VAL/lund_undist) restricted
#   to the training views it registered, lund_01..14 (the validation views lund_15..21 and their
#   points' observations removed: scripts/colmap_model_subset.py), packed with dense depth (Delaunay
#   triangles up to 64 px) at long side 512. cyprus has no training views (all ten validate).
# street.safetensors: rendered streets and courtyards (scripts/render_street_pairs.py), the facades
#   from the train split of the photo pack PHOTOS (default VAL/pack_1024.safetensors: Urban100's
#   train photos; its val split is never used), exact depth, 512x384.
set -euo pipefail
cd "$(dirname "$0")/.."
RCM=${RCM:-build/tools/rcm}
VAL=${VAL:-../val}
WORK=${WORK:-../b47}
PHOTOS=${PHOTOS:-$VAL/pack_1024.safetensors}
SCENES=${SCENES:-60}
PY=$( [ -x /usr/bin/python3 ] && echo /usr/bin/python3 || echo python3 )
mkdir -p "$WORK"
test -f "$VAL/lund_undist/sparse_txt/images.txt" || { echo "make_building_packs: run scripts/make_building_sets.sh first ($VAL/lund_undist missing)" >&2; exit 1; }
rm -rf "$WORK/lund_train_model"
"$PY" scripts/colmap_model_subset.py "$VAL/lund_undist/sparse_txt" --names 'lund_(0[1-9]|1[0-4])\.' \
  --output "$WORK/lund_train_model"
"$RCM" pack --colmap-model "$WORK/lund_train_model" --images "$VAL/lund_undist/images" --max-side 512 \
  --max-triangle-edge 64 --output "$WORK/lund_train.safetensors" --force
if [ ! -f "$WORK/street/pairs.txt" ]; then
  rm -rf "$WORK/street"
  "$PY" scripts/render_street_pairs.py "$PHOTOS" --output "$WORK/street" --scenes "$SCENES" --views 6 --seed 0
fi
"$RCM" pack --depth-pairs "$WORK/street/pairs.txt" --output "$WORK/street.safetensors" --force
