#!/usr/bin/env bash
# The GPU burst's recipe, checked on the CPU so that it cannot rot (ctest
# tools/rcm_gpu_recipe_cpu_steps; issue 47):
#   bash scripts/check_gpu_recipe.sh RCM WORK_DIR
# RCM: an OpenCV build's rcm (it packs the photos and trains); WORK_DIR is
# replaced. scripts/gpu_prepare.sh packs six of the training photos (under
# their names in the full pack, so in the same splits: four train, two val)
# and cuts the pack into parts, as it does for the device's carry;
# scripts/gpu_train.sh joins them and runs the recipe (scripts/gpu_recipe.sh)
# from models/rcm.safetensors with this rcm on the CPU for two steps of two
# pairs (its validation: the pack's two val photos), then exports the F16
# weights and cuts them for the way back. Checked: the command is the recipe's
# flags, then the machine's (with a tiny rendered street pack in the burst's
# depth folder, so the shipped mix's 30 % depth pairs); the pairs are at least 512x384; the run is RCM
# from the shipped weights; the two steps ran and validated; the checkpoint,
# the F16 export and its parts, which join to it.
# Needs RCM_SHARED_DIR (CI sets it to ../shared). Exit 0 passed, 1 failed,
# 77 skipped.
set -euo pipefail
rcm="$1" work="$2"
repo="$(cd "$(dirname "$0")/.." && pwd)"
skip() { echo "skipped: $*"; exit 77; }
fail() { echo "FAILED: $*"; exit 1; }
test -n "${RCM_SHARED_DIR:-}" || skip "RCM_SHARED_DIR is not set (CI sets it to ../shared)"
shared="$(cd "$RCM_SHARED_DIR" && pwd)"
for f in "$shared/data/train_photos" "$shared/pretrained/magicpoint_coco_s2.safetensors" \
         "$repo/models/rcm.safetensors"; do
  test -e "$f" || skip "$f is missing"
done
test -x "$rcm" || fail "$rcm is not an executable"
rcm="$(cd "$(dirname "$rcm")" && pwd)/$(basename "$rcm")"
rm -rf "$work"
mkdir -p "$work"
work="$(cd "$work" && pwd)"
train=(bsds/BSDS500_data_images_test_100007.jpg urban100/CUrban100_img_001.jpg
       sunhays80/CSun_Hays80_abbey_sun_asztnlqhlrvirneh.jpg kodak24/testsets_Kodak24_kodim01.jpg)
val=(bsds/BSDS500_data_images_test_10081.jpg urban100/CUrban100_img_004.jpg)
for p in "${train[@]}" "${val[@]}"; do
  test -f "$shared/data/train_photos/$p" || skip "$shared/data/train_photos/$p is missing"
  mkdir -p "$work/photos/$(dirname "$p")"
  ln -s "$shared/data/train_photos/$p" "$work/photos/$p"
done

# The shipped mix's building pairs: a tiny rendered street pack in the burst's depth folder.
python=$( [ -x /usr/bin/python3 ] && echo /usr/bin/python3 || echo python3 )
"$python" -c "import cv2, numpy" 2> /dev/null || skip "python3 with cv2 and numpy is missing (scripts/render_street_pairs.py)"
mkdir -p "$work/gpu/depth"
"$rcm" pack "$work/photos" --output "$work/textures.safetensors" --max-side 400 > "$work/textures.log" 2>&1 ||
  { cat "$work/textures.log"; fail "packing the textures failed"; }
"$python" "$repo/scripts/render_street_pairs.py" "$work/textures.safetensors" --output "$work/street" \
  --scenes 2 --views 4 --size 160x128 --min-overlap 0.05 > "$work/render.log" 2>&1 ||
  { cat "$work/render.log"; fail "render_street_pairs.py failed"; }
"$rcm" pack --depth-pairs "$work/street/pairs.txt" --output "$work/gpu/depth/street.safetensors" \
  > "$work/street_pack.log" 2>&1 || { cat "$work/street_pack.log"; fail "packing the rendered pairs failed"; }

export RCM_BIN="$rcm" RCM_SHARED_DIR="$shared" RCM_GPU_DIR="$work/gpu"
log="$work/prepare.log"
RCM_GPU_PART_BYTES=150000 bash "$repo/scripts/gpu_prepare.sh" "$work/photos" > "$log" 2>&1 ||
  { cat "$log"; fail "gpu_prepare.sh failed"; }
grep -q "packed 6 photos (4 train, 2 val" "$log" || { cat "$log"; fail "the pack is not 4 train + 2 val photos"; }
test -f "$work/gpu/photos.pack.safetensors.part01" || { cat "$log"; fail "gpu_prepare.sh did not cut the pack into parts"; }
test ! -e "$work/gpu/photos.pack.safetensors" || fail "gpu_prepare.sh left the whole pack beside its parts"

out="$work/out" run="$work/run"
RCM_DEVICE=cpu RCM_GPU_STEPS=2 RCM_GPU_BATCH=2 RCM_THREADS=2 RCM_WORKERS=2 RCM_GPU_BUDGET_S=240 \
  RCM_GPU_RUN_DIR="$run" OUT="$out" bash "$repo/scripts/gpu_train.sh" > "$work/train_stdout.log" 2>&1 ||
  { cat "$work/train_stdout.log"; fail "gpu_train.sh failed"; }
log="$out/train.log"
test -f "$log" || fail "gpu_train.sh wrote no $log"
show() { cat "$work/train_stdout.log"; fail "$*"; }

# The command: the recipe's flags exactly, then the machine's settings.
RCM_RECIPE_PHOTOS="$work/gpu/photos.pack.safetensors" RCM_RECIPE_BASE="$work/gpu/magicpoint_coco_s2.safetensors"
RCM_RECIPE_INIT=models/rcm.safetensors RCM_RECIPE_DEPTH_PACKS="$work/gpu/depth/street.safetensors"
# shellcheck source=scripts/gpu_recipe.sh
source "$repo/scripts/gpu_recipe.sh"
grep -qF -- "gpu_train: $rcm train ${RCM_RECIPE_FLAGS[*]} --output $run --resume --device cpu --batch 2 --steps 2 " "$log" ||
  show "gpu_train.sh did not run the recipe's flags (scripts/gpu_recipe.sh) first"
grep -q "joined the photo pack from [2-9] parts" "$log" "$work/train_stdout.log" || show "the pack was not joined from its parts"
# What the trainer made of them.
line=$(grep -m1 "^rcm train: rcm, " "$log") || show "no 'rcm train: rcm, ...' line: not RCM"
[[ "$line" =~ ,\ ([0-9]+)x([0-9]+),\ scale ]] || show "no pair size in: $line"
test $((BASH_REMATCH[1] * BASH_REMATCH[2])) -ge $((512 * 384)) || show "pairs of ${BASH_REMATCH[1]}x${BASH_REMATCH[2]}, below 512x384"
[[ "$line" == *"4 train / 2 val photos"* ]] || show "not the 4 train + 2 val photos: $line"
[[ "$line" == *"mixed: 0.30 of depth pairs: "*"street.safetensors"* ]] || show "not 30 % depth pairs from the rendered pack: $line"
grep -q '"init_weights": "models/rcm.safetensors"' "$run/run.json" || show "the run does not start from models/rcm.safetensors"
grep -q '"variant": "rcm"' "$run/run.json" || show "the run is not RCM"
grep -q "rcm train: step 2/2, checkpoint " "$log" || show "the two steps did not run"
# The last row of log.csv (step 2) has its validation.
awk -F, 'NR == 1 {for (i = 1; i <= NF; ++i) if ($i == "val_precision") c = i}
         END {exit !(c && $1 == 2 && $c != "")}' "$run/log.csv" || show "step 2 was not validated (log.csv)"
# The checkpoint, the F16 weights and their parts for the way back.
test -f "$run/checkpoints/latest" || show "no checkpoints/latest"
test "$(cat "$run/checkpoints/latest")" = step_00000002.safetensors || show "the latest checkpoint is not step 2"
test -f "$run/checkpoints/step_00000002.safetensors" || show "no checkpoint of step 2"
f16="$out/model_f16.safetensors"
test -f "$f16" || show "no F16 export"
test "$(stat -c %s "$f16")" -lt $((40 * 1048576)) || show "the F16 export is not F16 weights ($(stat -c %s "$f16") bytes)"
{ test -f "$f16.part00" && test -f "$f16.sha256"; } || show "the F16 export (over 15 MiB) was not cut into parts"
test "$(cat "$f16".part* | sha256sum | cut -d' ' -f1)" = "$(cat "$f16.sha256")" || show "the F16 parts do not join to its sha256"
test "$(sha256sum < "$f16" | cut -d' ' -f1)" = "$(cat "$f16.sha256")" || show "the F16 sha256 is not the export's"
for p in "$f16".part*; do
  test "$(stat -c %s "$p")" -le 15728640 || show "$p is over 15 MiB"
done
test -f "$out/log.csv" || show "log.csv was not copied to OUT"
echo "passed: the GPU recipe ran 2 steps on the CPU ($line)"
