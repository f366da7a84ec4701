# shellcheck shell=bash
# The shipped RCM model's training recipe as `rcm train` flags, in one place:
# sourced (not run) by scripts/gpu_train.sh, the GPU burst, and by
# scripts/check_gpu_recipe.sh, its CI check (ctest tools/rcm_gpu_recipe_cpu_steps),
# so that the check runs the flags the burst runs.
#
# The flags are those of `pairs13`, the last sitting in the shipped weights
# (models/HISTORY.md, "Building pairs in training"): models/rcm.safetensors is
# 0.5 * the eighth model + 0.5 * `pairs13` step 1100 (WiSE-FT). `pairs13` is
# `pairs10`'s command (homography pairs to 6x, bf16, 512x384) from the shipped
# weights with 30 % depth pairs of streets: the rendered street pack
# (scripts/render_street_pairs.py) and lund's training views
# (scripts/make_building_packs.sh). History's command line:
#   rcm train --init models/rcm.safetensors --init-extractor magicpoint_coco_s2.safetensors
#     --photos pack_1024.safetensors --size 512x384 --batch 1 --lr 5e-5 --warmup 20
#     --final-lr-ratio 0.2 --steps 1100 --max-keypoints 512 --pad-keypoints 512 --max-scale 6
#     --seed 41 --coarse-log-unclamped --checkpoint-every 550 --validate-every 550
#     --validation-pairs 12 --precision bf16 --depth-pack street.safetensors
#     --depth-pack lund_train.safetensors --depth-share 0.3 --depth-max-side 512
# The depth packs are the caller's (RCM_RECIPE_DEPTH_PACKS): without them the
# flags are `pairs10`'s, homography pairs only.
#
# Set before sourcing:
#   RCM_RECIPE_PHOTOS  the photo pack (rcm pack; the sitting's was --max-side 1024)
#   RCM_RECIPE_BASE    the frozen base, magicpoint_coco_s2.safetensors
#   RCM_RECIPE_INIT    the start (default models/rcm.safetensors, the shipped weights)
#   RCM_RECIPE_DEPTH_PACKS  depth packs, space-separated (optional: the 30 % building pairs)
# Defines the bash array RCM_RECIPE_FLAGS. The machine's settings (--output,
# --device, --threads, --workers, --max-seconds, --export-f16, a larger
# --batch on a GPU, fewer --steps in a check) are the caller's: given after
# these flags they win, since `rcm train` takes a flag's last value.
: "${RCM_RECIPE_PHOTOS:?set RCM_RECIPE_PHOTOS (the photo pack) before sourcing scripts/gpu_recipe.sh}"
: "${RCM_RECIPE_BASE:?set RCM_RECIPE_BASE (magicpoint_coco_s2.safetensors) before sourcing scripts/gpu_recipe.sh}"
RCM_RECIPE_INIT="${RCM_RECIPE_INIT:-models/rcm.safetensors}"
# shellcheck disable=SC2034  # used by the scripts that source this one
RCM_RECIPE_FLAGS=(
  --variant rcm --init "$RCM_RECIPE_INIT" --init-extractor "$RCM_RECIPE_BASE"
  --photos "$RCM_RECIPE_PHOTOS"
  --size 512x384 --batch 1 --lr 5e-5 --warmup 20 --final-lr-ratio 0.2 --steps 1100
  --max-keypoints 512 --pad-keypoints 512 --max-scale 6 --seed 41 --coarse-log-unclamped
  --checkpoint-every 550 --validate-every 550 --validation-pairs 12 --precision bf16
)
for depth_pack in ${RCM_RECIPE_DEPTH_PACKS:-}; do RCM_RECIPE_FLAGS+=(--depth-pack "$depth_pack"); done
if [ -n "${RCM_RECIPE_DEPTH_PACKS:-}" ]; then
  RCM_RECIPE_FLAGS+=(--depth-share 0.3 --depth-max-side 512)
fi
