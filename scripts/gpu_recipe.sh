# shellcheck shell=bash
# The shipped RCM model's training recipe as `rcm train` flags, in one place:
# sourced (not run) by scripts/gpu_train.sh, the GPU burst, and by
# scripts/check_gpu_recipe.sh, its CI check (ctest tools/rcm_gpu_recipe_cpu_steps),
# so that the check runs the flags the burst runs.
#
# The flags are those of `pairs10`, the last sitting in the shipped weights
# (models/HISTORY.md, "bf16 training steps" and "Runs"): models/rcm.safetensors
# is 0.5 * `pairs8` step 1201 + 0.5 * `pairs10` step 1100 (WiSE-FT), with the
# zoom gap and source offset added to its metadata since. `pairs10` fine-tuned
# the fourth model; the burst fine-tunes the shipped model, as `pairs12` did
# (`pairs10`'s command from the fifth model's tensors). The mix is theirs:
# synthetic homography pairs from the photos of ../shared/data/train_photos
# only (the shipped RCM saw no depth pairs: `pairs9` and `pairs11`, which
# mixed them in, were not picked). History's command line:
#   rcm train --init models/rcm.safetensors --init-extractor magicpoint_coco_s2.safetensors
#     --photos pack_1024.safetensors --size 512x384 --batch 1 --lr 5e-5 --warmup 20
#     --final-lr-ratio 0.2 --steps 1100 --max-keypoints 512 --pad-keypoints 512 --max-scale 6
#     --seed 41 --coarse-log-unclamped --checkpoint-every 550 --validate-every 550
#     --validation-pairs 12 --threads 2 --workers 1 --precision bf16
#
# Set before sourcing:
#   RCM_RECIPE_PHOTOS  the photo pack (rcm pack; the sitting's was --max-side 1024)
#   RCM_RECIPE_BASE    the frozen base, magicpoint_coco_s2.safetensors
#   RCM_RECIPE_INIT    the start (default models/rcm.safetensors, the shipped weights)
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
