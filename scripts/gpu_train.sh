#!/usr/bin/env bash
# Run ON THE GPU MACHINE (PyTorch with its C++ LibTorch and CUDA, no OpenCV):
# builds the OpenCV-free core and `rcm train` against PyTorch's LibTorch, then
# trains for a fixed wall-clock budget and leaves a checkpoint that resumes
# anywhere (CPU or GPU; `rcm train --resume` with the same options).
#   RCM_GPU_BUDGET_S=540 OUT=/some/dir bash scripts/gpu_train.sh [extra rcm train flags]
# RCM_DEVICE (default cuda) and RCM_PYTHON (default python3) override the
# device and the Python whose torch provides LibTorch (e.g. a CPU dry run).
# Starts easy (--max-scale 1.5: at 4x the coarse loss did not move in the
# first 600 CPU steps); pass a wider --max-scale when resuming later leases.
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
build-gpu/tools/rcm train --device "${RCM_DEVICE:-cuda}" --photos "$gpu/photos.pack.safetensors" --output "$out/run" \
  --variant rcm-lite --no-freeze-extractor --detector-weight 1 --max-scale 1.5 --batch 4 --lr 6e-4 --warmup 200 \
  --steps 20000 --max-keypoints 1024 --pad-keypoints 1024 --checkpoint-every 250 \
  --validate-every 500 --validation-pairs 32 --workers 4 --threads 4 --max-seconds "$left" \
  "${resume[@]}" "$@" 2>&1 | tr '\r' '\n' | tail -40
echo "gpu_train: checkpoints in $out/run/checkpoints (latest: $(cat "$out/run/checkpoints/latest" 2>/dev/null))"
