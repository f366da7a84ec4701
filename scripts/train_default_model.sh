#!/usr/bin/env bash
# The default model's training run (issue 13): RCM-Lite on the frozen
# MagicPoint base (../shared/pretrained, MIT), synthetic homography pairs from
# ../shared/data/train_photos, validated on the pack's val split and on real
# data (graf, strecha_entry_p10) every 1000 steps. One run, stopped and
# resumed many times:
#   - the run folder lives outside the work tree, in one fixed place
#     ($RCM_RUN_DIR, default ../runs/rcm-lite-magicpoint beside the checkout);
#   - when it holds a run, the run is resumed; when it does not, a new run
#     starts from the latest shipped weights in models/ (or from the base alone);
#   - it runs at the lowest CPU priority, and --max-seconds (RCM_TRAIN_SECONDS)
#     stops it with a checkpoint before a deadline.
#   RCM_TRAIN_SECONDS=7200 bash scripts/train_default_model.sh [extra rcm train flags, e.g. --max-scale 3]
# The recipe and every run are recorded in models/MODEL_CARD.md.
set -euo pipefail
cd "$(dirname "$0")/.."
shared="${RCM_SHARED_DIR:-../shared}"
run="${RCM_RUN_DIR:-../runs/rcm-lite-magicpoint}"
pack="${RCM_PACK:-$(dirname "$run")/pack_1024.safetensors}"
rcm="${RCM_BIN:-build/tools/rcm}"
test -x "$rcm" || { echo "train_default_model: build rcm first ($rcm missing)" >&2; exit 1; }
mkdir -p "$(dirname "$run")"
# The photos at up to 1024 px (220 MB, not committed): zoomed views keep real detail.
test -f "$pack" || "$rcm" pack "$shared/data/train_photos" --output "$pack" --max-side 1024
start=()
if [ ! -f "$run/run.json" ] && [ -f models/rcm_lite.safetensors ]; then
  start=(--init models/rcm_lite.safetensors)
  echo "train_default_model: no run in $run; starting from models/rcm_lite.safetensors"
fi
data="$shared/data"
exec nice -n 19 "$rcm" train --photos "$pack" --output "$run" --resume "${start[@]}" \
  --variant rcm-lite --init-extractor "$shared/pretrained/magicpoint_coco_s2.safetensors" \
  --batch 1 --lr 6e-4 --warmup 100 --final-lr-ratio 0.05 --steps 30000 \
  --max-keypoints 512 --pad-keypoints 512 --max-scale 1.5 --seed 3 \
  --checkpoint-every 250 --keep 4 --validate-every 250 --validation-pairs 16 \
  --real-homography "$data/homography/graf" \
  --real-pose-pairs "$data/pose/strecha_entry_p10/pairs_with_gt.txt" \
  --real-pose-images "$data/pose/strecha_entry_p10/images" --real-every 1000 \
  --threads 2 --workers 1 --max-seconds "${RCM_TRAIN_SECONDS:-0}" "$@"
