#!/usr/bin/env bash
# Run HERE (the Debian machine, with build/tools/rcm) before a GPU lease:
# gathers into .cache/gpu/ (ignored by git, sent with the device tool's
# `carry`) what the burst (scripts/gpu_train.sh, the recipe in
# scripts/gpu_recipe.sh) needs that the GPU machine lacks:
#   - the header-only CLI11 and nlohmann-json with their CMake configs (for
#     its OpenCV-free build of rcm);
#   - the recipe's frozen base, MagicPoint (MIT, 3.7 MB);
#   - the recipe's photos as a photo pack: all of ../shared/data/train_photos
#     (the shipped model's mix is homography pairs from these only) at long
#     side RCM_GPU_PACK_SIDE.
# The start, models/rcm.safetensors, is tracked and travels with the tree.
#   bash scripts/gpu_prepare.sh [PHOTO_DIR=$RCM_SHARED_DIR/data/train_photos]
# RCM_BIN (default build/tools/rcm), RCM_SHARED_DIR (default ../shared),
# RCM_GPU_DIR (default .cache/gpu; keep it in an ignored folder).
#
# Why 320 px and not the sitting's 1024 (210 MiB): the device tool sends the
# working tree and the carried paths, at most 64 MiB a call, and 44 MiB of the
# tree is tracked (41.6 MB of it the two shipped models). 320 is the smallest
# long side at which every photo keeps a shorter side of 128 px, which `rcm
# train` needs (min_photo_side): the widest, sunhays80's coast (1024x426), is
# 320x133 there; at the old 280 it was 280x116 and training stopped with an
# error whenever it drew that (train-split) photo. The pack is then 48 MiB.
# When the pack does not fit beside the tree and the rest in one call, it is
# cut into parts that gpu_train.sh joins and checks against its SHA-256 on the
# GPU machine; $RCM_GPU_DIR/carry_plan.txt lists each call's carry (at 320
# px today: three calls). The machine keeps ignored files between calls only
# while it is warm (30 s after a call), so make the calls back to back.
# RCM_GPU_PART_BYTES sets the part size instead (the CI check uses it);
# RCM_GPU_MARGIN_BYTES (1 MiB) is left free for edits before the lease.
# Then, on the GPU machine: bash scripts/gpu_train.sh (see there).
set -euo pipefail
cd "$(dirname "$0")/.."
shared="${RCM_SHARED_DIR:-../shared}"
photos="${1:-$shared/data/train_photos}"
dest="${RCM_GPU_DIR:-.cache/gpu}"
rcm="${RCM_BIN:-build/tools/rcm}"
side="${RCM_GPU_PACK_SIDE:-320}"
base="$shared/pretrained/magicpoint_coco_s2.safetensors"
test -x "$rcm" || { echo "gpu_prepare: build rcm first ($rcm missing)" >&2; exit 1; }
test -f "$base" || { echo "gpu_prepare: the recipe's base $base is missing" >&2; exit 1; }
mkdir -p "$dest"
# What an earlier gpu_prepare.sh left (its pack, parts of another size, the
# old Lite recipe's init_f16.safetensors) goes first.
rm -rf "$dest/prefix" "$dest/init_f16.safetensors" "$dest/magicpoint_coco_s2.safetensors" "$dest/carry_plan.txt"
rm -f "$dest"/photos.pack.safetensors*
mkdir -p "$dest/prefix/include" "$dest/prefix/share/cmake"
for pkg in CLI11 nlohmann_json; do
  test -d "/usr/share/cmake/$pkg" || { echo "gpu_prepare: /usr/share/cmake/$pkg missing (run scripts/install_deps.sh)" >&2; exit 1; }
  cp -r "/usr/share/cmake/$pkg" "$dest/prefix/share/cmake/"
done
cp -r /usr/include/CLI /usr/include/nlohmann "$dest/prefix/include/"
cp "$base" "$dest/magicpoint_coco_s2.safetensors"
pack="$dest/photos.pack.safetensors"
"$rcm" pack "$photos" --output "$pack" --max-side "$side" --force
sha256sum < "$pack" | cut -d' ' -f1 > "$pack.sha256"

# What one call may carry beside the tree.
bytes() { du -sb "$@" | awk '{s += $1} END {print s + 0}'; }
pack_bytes=$(stat -c %s "$pack")
fixed=$(bytes "$dest/prefix" "$dest/magicpoint_coco_s2.safetensors" "$pack.sha256")
if [ -n "${RCM_GPU_PART_BYTES:-}" ]; then
  first="$RCM_GPU_PART_BYTES" room="$RCM_GPU_PART_BYTES"
else
  git rev-parse --is-inside-work-tree > /dev/null 2>&1 ||
    { echo "gpu_prepare: not a git checkout, so what travels cannot be sized: set RCM_GPU_PART_BYTES" >&2; exit 1; }
  tree=$({ git ls-files -z; git ls-files -z --others --exclude-standard; } |
    { xargs -0 -r stat -c %s -- 2> /dev/null || true; } | awk '{s += $1} END {print s + 0}')
  room=$((64 * 1048576 - tree - ${RCM_GPU_MARGIN_BYTES:-1048576}))
  first=$((room - fixed - 4096))
  test "$first" -ge 1048576 ||
    { echo "gpu_prepare: the working tree ($((tree / 1048576)) MiB) leaves no room for the pack in a call's 64 MiB" >&2; exit 1; }
  echo "gpu_prepare: the tree sends $((tree / 1048576)) MiB a call; $((room / 1048576)) MiB are left to carry"
fi
test "$room" -ge 1 || { echo "gpu_prepare: RCM_GPU_PART_BYTES must be a positive byte count" >&2; exit 1; }
plan="$dest/carry_plan.txt"
# shellcheck disable=SC2016  # $OUT is the device's, written as it is
burst='RCM_GPU_BUDGET_S=540 OUT=$OUT bash scripts/gpu_train.sh'
{
  echo "# The device calls for a burst ($(date -u '+%F %T') UTC, scripts/gpu_prepare.sh): each"
  echo "# carry below, in order, back to back while the machine is warm; the last call runs it."
} > "$plan"
if [ "$pack_bytes" -le "$first" ]; then
  echo "call 1: carry [\"$dest\"]; command: $burst" >> "$plan"
else
  off=0 i=0
  while [ "$off" -lt "$pack_bytes" ]; do
    len=$room
    if [ "$i" -eq 0 ]; then len=$first; fi
    printf -v part '%s.part%02d' "$pack" "$i"
    dd if="$pack" of="$part" bs=1M iflag=skip_bytes,count_bytes skip="$off" count="$len" status=none
    off=$((off + len)) i=$((i + 1))
  done
  echo "$i" > "$pack.parts"
  rm "$pack"
  for ((k = 0; k < i; ++k)); do
    printf -v part '%s.part%02d' "$pack" "$k"
    carry="\"$part\""
    if [ "$k" -eq 0 ]; then
      carry="\"$dest/prefix\", \"$dest/magicpoint_coco_s2.safetensors\", \"$pack.sha256\", \"$pack.parts\", $carry"
    fi
    cmd=true
    if [ "$k" -eq $((i - 1)) ]; then cmd=$burst; fi
    echo "call $((k + 1)): carry [$carry]; command: $cmd" >> "$plan"
  done
  echo "gpu_prepare: the pack ($((pack_bytes / 1048576)) MiB) is cut into $i parts, one a call"
fi
du -sh "$dest"
cat "$plan"
echo "gpu_prepare: carry $dest to the GPU machine as $plan says and run scripts/gpu_train.sh there"
