#!/usr/bin/env bash
# The default model in one sitting (issue 18): RCM on the frozen MagicPoint
# base (../shared/pretrained, MIT), synthetic homography pairs from
# ../shared/data/train_photos.
#   1. descriptors first: `rcm train-descriptors` trains the descriptor head,
#      lin*/merge_c and the switcher with a loss of their own (dual-softmax NLL
#      on the GT cells) on cached pairs, and initialises the matcher from them
#      (attention as the identity, the assignment on the trained descriptors),
#      so the model matches before it has seen the paper's losses;
#   2. the paper's losses (coarse focal, fine, switch) from that start with
#      `rcm train`, for a fixed time budget;
#   3. the result exported as F16 to $RUN/rcm.safetensors (copy it to models/
#      when it beats the shipped one on the real-data validation), with the
#      match threshold $RCM_MATCH_THRESHOLD (0.2) and, when set, the fine-stage
#      bound $RCM_MAX_FINE_STD in its metadata.
# When models/rcm.safetensors exists, step 1 is skipped and step 2 fine-tunes
# the shipped model: nothing depends on a run folder surviving a sitting.
#   RCM_STAGE1_STEPS=1500 RCM_TRAIN_SECONDS=3600 bash scripts/train_default_model.sh
# The recipe and every run are recorded in models/MODEL_CARD.md.
set -euo pipefail
cd "$(dirname "$0")/.."
shared="${RCM_SHARED_DIR:-../shared}"
run="${RCM_RUN_DIR:-../runs/rcm-default}"
pack="${RCM_PACK:-$(dirname "$run")/pack_1024.safetensors}"
rcm="${RCM_BIN:-build/tools/rcm}"
threads="${RCM_THREADS:-2}"
test -x "$rcm" || { echo "train_default_model: build rcm first ($rcm missing)" >&2; exit 1; }
mkdir -p "$run"
base="$shared/pretrained/magicpoint_coco_s2.safetensors"
# The photos at up to 1024 px (220 MB, not committed): zoomed views keep real detail.
test -f "$pack" || "$rcm" pack "$shared/data/train_photos" --output "$pack" --max-side 1024

start=models/rcm.safetensors
# Fine-tuning the shipped model wants a gentler start than training from the
# descriptor stage: at 2e-4 with 20 warm-up steps its precision fell from 0.41
# to 0.10 in 400 steps; at 1e-4 with 100 it rose (models/MODEL_CARD.md, pairs4).
lr=1e-4 warmup=100
if [ ! -f "$start" ]; then
  lr=2e-4 warmup=50
  start="$run/descriptors/model.safetensors"
  test -f "$start" || "$rcm" train-descriptors --photos "$pack" --output "$run/descriptors" \
    --variant rcm --init-extractor "$base" --steps "${RCM_STAGE1_STEPS:-1500}" --batch 4 \
    --lr 1e-3 --cached-pairs 600 --max-keypoints 1024 --max-scale 4 --validate-every 250 \
    --validation-pairs 32 --seed 1 --threads "$threads"
fi
data="$shared/data"
"$rcm" train --photos "$pack" --output "$run/pairs" --resume --init "$start" \
  --variant rcm --init-extractor "$base" \
  --batch 1 --lr "$lr" --warmup "$warmup" --final-lr-ratio 0.1 --steps "${RCM_STAGE2_STEPS:-3000}" \
  --max-keypoints 512 --pad-keypoints 512 --max-scale "${RCM_MAX_SCALE:-4}" --seed 3 \
  --coarse-log-unclamped --checkpoint-every 250 --keep 3 --validate-every 250 --validation-pairs 16 \
  --real-homography "$data/homography/graf" \
  --real-pose-pairs "$data/pose/strecha_entry_p10/pairs_with_gt.txt" \
  --real-pose-images "$data/pose/strecha_entry_p10/images" --real-every 500 \
  --threads "$threads" --workers 1 --max-seconds "${RCM_TRAIN_SECONDS:-3600}" "$@"
"$rcm" export --weights "$run/pairs/checkpoints/$(cat "$run/pairs/checkpoints/latest")" \
  --output "$run/rcm.safetensors" --match-threshold "${RCM_MATCH_THRESHOLD:-0.2}" \
  ${RCM_MAX_FINE_STD:+--max-fine-std "$RCM_MAX_FINE_STD"} --force
echo "train_default_model: exported $run/rcm.safetensors"
