#!/usr/bin/env bash
# The GPU burst. Run ON THE GPU MACHINE (PyTorch with its C++ LibTorch and
# CUDA, no OpenCV): builds the OpenCV-free core and `rcm train` against
# PyTorch's LibTorch, then trains the shipped RCM model's recipe
# (scripts/gpu_recipe.sh: `pairs13`'s flags, homography pairs to 6x at
# 512x384 and 30 % depth pairs, bf16 steps) from the shipped weights, models/rcm.safetensors, for
# a fixed wall-clock budget, with more pairs per step than the CPU sitting.
#   RCM_GPU_BUDGET_S=540 OUT=/some/dir bash scripts/gpu_train.sh [extra rcm train flags]
# Needs $RCM_GPU_DIR (default .cache/gpu) from scripts/gpu_prepare.sh, carried
# as its carry_plan.txt says. Depth packs in $RCM_GPU_DIR/depth/*.safetensors
# are mixed in as the shipped recipe mixes its building pairs (30 %); the
# sitting's own packs (643 + 122 MB) are beyond a carry of 64 MiB (about 20 MiB
# of a call is left beside the tree), so carry a small rendered one
# (render_street_pairs.py --scenes 2: about ten pairs, 2 MB each) or train
# homography pairs only. Brings back in $OUT: the F16 weights
# (model_f16.safetensors; cut into .partNN files of at most 15 MiB with its
# .sha256 when larger, as the device tool brings back no bigger file: join
# them with `cat model_f16.safetensors.part* > model_f16.safetensors`),
# train.log, and the run's log.csv and loss_curve.svg. Then make the candidate
# as the shipped model was made (WiSE-FT and its calibrated settings) and judge
# it by the rule (models/MODEL_CARD.md, "Choosing a model"):
#   rcm export --weights model_f16.safetensors --interpolate-from models/rcm.safetensors
#     --alpha 0.5 --match-threshold 0.2 --max-fine-std 0.65 --zoom-gap 1.8
#     --source-offset 0.11,-0.42 --epipolar-band 8 --output candidate.safetensors
# The run folder, RCM_GPU_RUN_DIR (default .cache/gpu_run: ignored, so a warm
# machine keeps it between calls, where $OUT is emptied), is resumed when it
# holds a run (the budget then adds to it; `rcm train --resume` with the same
# options resumes it anywhere, CPU or GPU).
# Settings: RCM_DEVICE (cuda), RCM_GPU_BATCH (8 pairs a step), RCM_GPU_STEPS
# (the recipe's 1100), RCM_THREADS and RCM_WORKERS (8 each), RCM_GPU_INIT (the
# start; default models/rcm.safetensors), RCM_PYTHON (python3, whose torch
# provides LibTorch), RCM_BIN (an rcm already built: no build, e.g. the CPU
# check scripts/check_gpu_recipe.sh), RCM_GPU_RETURN_BYTES (15 MiB). Flags
# after the script's name are passed last and win.
set -euo pipefail
cd "$(dirname "$0")/.."
budget="${RCM_GPU_BUDGET_S:-540}"
out="${OUT:-out}"
gpu="${RCM_GPU_DIR:-.cache/gpu}"
run="${RCM_GPU_RUN_DIR:-.cache/gpu_run}"
pack="$gpu/photos.pack.safetensors"
base="$gpu/magicpoint_coco_s2.safetensors"
init="${RCM_GPU_INIT:-models/rcm.safetensors}"
missing() { echo "gpu_train: $1: run scripts/gpu_prepare.sh first and carry $gpu as its carry_plan.txt says" >&2; exit 1; }
test -f "$pack.sha256" || missing "$pack.sha256 missing"
test -f "$base" || missing "$base missing"
test -f "$init" || { echo "gpu_train: the start $init is missing" >&2; exit 1; }
start=$(date +%s)
# The photo pack, joined from its parts when it travelled in several calls
# (and joined again when a pack left by an earlier burst is another).
want=$(cat "$pack.sha256")
sha() { sha256sum < "$1" | cut -d' ' -f1; }
if [ ! -f "$pack" ] || [ "$(sha "$pack")" != "$want" ]; then
  test -f "$pack.parts" || missing "$pack missing or not the one of $pack.sha256"
  n=$(cat "$pack.parts")
  parts=()
  for ((i = 0; i < n; ++i)); do
    printf -v part '%s.part%02d' "$pack" "$i"
    test -f "$part" || missing "$part missing (part $((i + 1)) of $n: its call's carry did not reach this machine, or the machine was given back between calls)"
    parts+=("$part")
  done
  cat "${parts[@]}" > "$pack.tmp"
  test "$(sha "$pack.tmp")" = "$want" || { rm -f "$pack.tmp"; missing "the $n parts of $pack do not join to the pack of $pack.sha256"; }
  mv "$pack.tmp" "$pack"
  echo "gpu_train: joined the photo pack from $n parts"
fi
mkdir -p "$out"
if [ -n "${RCM_BIN:-}" ]; then
  rcm="$RCM_BIN"
  test -x "$rcm" || { echo "gpu_train: RCM_BIN=$rcm is not an executable" >&2; exit 1; }
else
  torch_prefix="$("${RCM_PYTHON:-python3}" -c 'import torch; print(torch.utils.cmake_prefix_path)')"
  mkdir -p build-gpu
  cmake -S . -B build-gpu -DCMAKE_BUILD_TYPE=Release -DRCM_WITH_OPENCV=OFF \
    -DRCM_BUILD_TESTS=OFF -DRCM_BUILD_BENCHMARKS=OFF \
    "-DCMAKE_PREFIX_PATH=$torch_prefix;$PWD/$gpu/prefix" > build-gpu/gpu_cmake.log 2>&1 ||
    { tail -30 build-gpu/gpu_cmake.log; exit 1; }
  cmake --build build-gpu -j"$(nproc)" > build-gpu/gpu_build.log 2>&1 || { tail -30 build-gpu/gpu_build.log; exit 1; }
  rcm=build-gpu/tools/rcm
fi
built=$(date +%s)
left=$((budget - (built - start)))
test "$left" -ge 60 || { echo "gpu_train: the build took $((built - start)) s of the $budget s budget; no time left to train" >&2; exit 1; }
echo "gpu_train: ready in $((built - start)) s; training for $left s"
RCM_RECIPE_PHOTOS="$pack" RCM_RECIPE_BASE="$base" RCM_RECIPE_INIT="$init"
# The shipped mix's 30 % building pairs: the depth packs in $gpu/depth, if any.
RCM_RECIPE_DEPTH_PACKS=""
for f in "$gpu"/depth/*.safetensors; do
  if [ -f "$f" ]; then RCM_RECIPE_DEPTH_PACKS+="${RCM_RECIPE_DEPTH_PACKS:+ }$f"; fi
done
if [ -n "$RCM_RECIPE_DEPTH_PACKS" ]; then
  echo "gpu_train: depth pairs (30 %) from $RCM_RECIPE_DEPTH_PACKS"
else
  echo "gpu_train: no depth packs in $gpu/depth: homography pairs only (the shipped model's mix adds 30 % building pairs)"
fi
# shellcheck source=scripts/gpu_recipe.sh
source scripts/gpu_recipe.sh
steps=()
if [ -n "${RCM_GPU_STEPS:-}" ]; then steps=(--steps "$RCM_GPU_STEPS"); fi
f16="$out/model_f16.safetensors"
rm -f "$f16" "$f16".part* "$f16.sha256"
# The recipe, then this machine's settings: more pairs per step, its device,
# threads and data workers, the budget. --resume starts afresh in an empty
# folder and continues a run there.
cmd=("$rcm" train "${RCM_RECIPE_FLAGS[@]}" --output "$run" --resume
     --device "${RCM_DEVICE:-cuda}" --batch "${RCM_GPU_BATCH:-8}" "${steps[@]}"
     --threads "${RCM_THREADS:-8}" --workers "${RCM_WORKERS:-8}" --max-seconds "$left"
     --export-f16 "$f16" "$@")
echo "gpu_train: ${cmd[*]}" | tee "$out/train.log"
"${cmd[@]}" 2>&1 | tr '\r' '\n' | tee -a "$out/train.log" | tail -40
cp "$run/log.csv" "$run/loss_curve.svg" "$out/" 2> /dev/null || true
limit="${RCM_GPU_RETURN_BYTES:-15728640}"
if [ "$(stat -c %s "$f16")" -gt "$limit" ]; then
  sha "$f16" > "$f16.sha256"
  split -b "$limit" -d -a 2 "$f16" "$f16.part"
  f16_parts=("$f16".part*)
  echo "gpu_train: $f16 also cut into ${#f16_parts[@]} parts (cat model_f16.safetensors.part* > model_f16.safetensors; its sha256 in $f16.sha256)"
fi
echo "gpu_train: weights (F16) in $f16; checkpoints in $run/checkpoints"
