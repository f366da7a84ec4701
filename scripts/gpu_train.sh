#!/usr/bin/env bash
# Run ON THE GPU MACHINE (PyTorch with its C++ LibTorch and CUDA, no OpenCV):
# builds the OpenCV-free core and `rcm train` against PyTorch's LibTorch, then
# trains for a fixed wall-clock budget and leaves a checkpoint that resumes
# anywhere (CPU or GPU; `rcm train --resume` with the same options).
#   RCM_GPU_BUDGET_S=540 OUT=/some/dir bash scripts/gpu_train.sh [extra rcm train flags]
# RCM_DEVICE (default cuda) and RCM_PYTHON (default python3) override the
# device and the Python whose torch provides LibTorch (e.g. a CPU dry run).
# Trains the default model's recipe (RCM-Lite on the frozen MagicPoint base)
# from the CPU run's latest weights when gpu_prepare.sh exported them; pass a
# wider --max-scale on later leases. Brings back F16 weights
# ($OUT/model_f16.safetensors) small enough to carry.
# Needs .cache/gpu/ from scripts/gpu_prepare.sh. A run folder already in
# $OUT/run is resumed (the budget then adds to it).
set -euo pipefail
cd "$(dirname "$0")/.."
budget="${RCM_GPU_BUDGET_S:-540}"
out="${OUT:-out}"
gpu=.cache/gpu
test -f "$gpu/photos.pack.safetensors" || { echo "gpu_train: $gpu missing: run scripts/gpu_prepare.sh first and carry it" >&2; exit 1; }
torch_prefix="$("${RCM_PYTHON:-python3}" -c 'import torch; print(torch.utils.cmake_prefix_path)')"
mkdir -p "$out"
start=$(date +%s)
cmake -S . -B build-gpu -DCMAKE_BUILD_TYPE=Release -DRCM_WITH_OPENCV=OFF \
  -DRCM_BUILD_TESTS=OFF -DRCM_BUILD_BENCHMARKS=OFF \
  "-DCMAKE_PREFIX_PATH=$torch_prefix;$PWD/$gpu/prefix" > "$out/gpu_cmake.log" 2>&1 ||
  { tail -30 "$out/gpu_cmake.log"; exit 1; }
cmake --build build-gpu -j"$(nproc)" > "$out/gpu_build.log" 2>&1 || { tail -30 "$out/gpu_build.log"; exit 1; }
built=$(date +%s)
left=$((budget - (built - start)))
test "$left" -ge 60 || { echo "gpu_train: the build took $((built - start)) s of the $budget s budget; no time left to train" >&2; exit 1; }
echo "gpu_train: built in $((built - start)) s; training for $left s"
resume=()
test -f "$out/run/run.json" && resume=(--resume)
init=()
if [ -z "${resume[*]}" ] && [ -f "$gpu/init_f16.safetensors" ]; then init=(--init "$gpu/init_f16.safetensors"); fi
# The default model's recipe (scripts/train_default_model.sh), on the GPU:
# the same base and losses, more pairs per step.
build-gpu/tools/rcm train --device "${RCM_DEVICE:-cuda}" --photos "$gpu/photos.pack.safetensors" --output "$out/run" \
  --variant rcm-lite --init-extractor "$gpu/magicpoint_coco_s2.safetensors" --max-scale 1.5 --batch 8 --lr 6e-4 \
  --warmup 200 --steps 30000 --max-keypoints 512 --pad-keypoints 512 --checkpoint-every 250 \
  --validate-every 500 --validation-pairs 32 --workers 8 --threads 8 --max-seconds "$left" \
  --export-f16 "$out/model_f16.safetensors" "${init[@]}" "${resume[@]}" "$@" 2>&1 | tr '\r' '\n' | tail -40
echo "gpu_train: weights (F16) in $out/model_f16.safetensors; checkpoints in $out/run/checkpoints"
