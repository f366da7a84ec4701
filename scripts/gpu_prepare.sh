#!/usr/bin/env bash
# Run HERE (the Debian machine) before a GPU lease: gathers what the GPU
# machine lacks into .cache/gpu/ (ignored by git, sent with the device tool's
# `carry`): the header-only CLI11 and nlohmann-json with their CMake configs,
# and a photo pack of at most about 40 MB.
#   bash scripts/gpu_prepare.sh [PHOTO_DIR=../shared/data/train_photos]
# Then, on the GPU machine: bash scripts/gpu_train.sh (see there).
set -euo pipefail
cd "$(dirname "$0")/.."
photos="${1:-../shared/data/train_photos}"
dest=.cache/gpu
mkdir -p "$dest/prefix/include" "$dest/prefix/share/cmake"
for pkg in CLI11 nlohmann_json; do
  test -d "/usr/share/cmake/$pkg" || { echo "gpu_prepare: /usr/share/cmake/$pkg missing (run scripts/install_deps.sh)" >&2; exit 1; }
  cp -r "/usr/share/cmake/$pkg" "$dest/prefix/share/cmake/"
done
cp -r /usr/include/CLI /usr/include/nlohmann "$dest/prefix/include/"
rcm=build/tools/rcm
test -x "$rcm" || { echo "gpu_prepare: build rcm first ($rcm missing)" >&2; exit 1; }
"$rcm" pack "$photos" --output "$dest/photos.pack.safetensors" --max-side 280 --force
# The frozen base of the default model (MIT, 3.7 MB) and, when there is one,
# the CPU run's latest weights as F16 (the optimizer state, ~140 MB, is too big
# to carry: the GPU run starts its own from these weights).
cp ../shared/pretrained/magicpoint_coco_s2.safetensors "$dest/"
run="${RCM_RUN_DIR:-../runs/rcm-lite-magicpoint}"
if [ -f "$run/checkpoints/latest" ]; then
  "$rcm" export --weights "$run/checkpoints/$(cat "$run/checkpoints/latest")" --output "$dest/init_f16.safetensors" --force 2>/dev/null ||
    echo "gpu_prepare: could not export the run's latest checkpoint; the GPU run starts from the base"
fi
du -sh "$dest"
echo "gpu_prepare: carry .cache/gpu to the GPU machine and run scripts/gpu_train.sh there"
