#!/usr/bin/env bash
# The model card's two building sets (issue 47), made from ../shared/data/multiview
# into VAL (default ../val), ground truth from COLMAP's SIFT reconstructions:
#   scripts/make_building_sets.sh            # ~6 min on 2 cores
# lund (a street of repeated house fronts, 29 views):
#   rcm sfm --method colmap-sift registers lund_01..21 (the street turns after 21;
#   22..29 do not join), SIMPLE_RADIAL k = 0.145, so the photos are undistorted by
#   COLMAP (VAL/lund_undist/images, PINHOLE 964x723). The validation views are the
#   street's last seven registered, lund_15..21: every pair of them that sees 15 of
#   the model's 3-D points in common (21 pairs, up to six views apart). Training may
#   use lund_01..14 and 22..29 only, never a pair among 15..21
#   (VAL/lund_train_views.txt lists them).
# cyprus (a stone arch, 10 views, one portrait, two upside down): all for
#   validation (too few to split). Per-image cameras diverge and a shared one does
#   not fit the portrait view, so the focal length COLMAP finds for the nine
#   landscape views (824 px, k = -0.047) is fixed for all ten (--camera 824
#   --camera-per-image, PINHOLE): every pair with 30 shared points (44 pairs).
# Each set's ground truth is checked by scripts/check_pose_pairs.py (SIFT matches
# that fit an F of their own, scored against the ground truth's).
set -euo pipefail
cd "$(dirname "$0")/.."
RCM=${RCM:-build/tools/rcm}
VAL=${VAL:-../val}
SHARED=${RCM_SHARED_DIR:-../shared}
MV=$SHARED/data/multiview
PY=$( [ -x /usr/bin/python3 ] && echo /usr/bin/python3 || echo python3 )
export QT_QPA_PLATFORM=offscreen
mkdir -p "$VAL"

echo "== lund"
[ -f "$VAL/lund_sift/sparse/images.txt" ] ||
  "$RCM" sfm "$MV/lund/images" --output "$VAL/lund_sift" --method colmap-sift --threads 2 --overwrite
rm -rf "$VAL/lund_undist"
colmap image_undistorter --image_path "$MV/lund/images" --input_path "$VAL/lund_sift/sparse" \
  --output_path "$VAL/lund_undist" --output_type COLMAP > "$VAL/lund_undist.log" 2>&1
mkdir -p "$VAL/lund_undist/sparse_txt"
colmap model_converter --input_path "$VAL/lund_undist/sparse" --output_path "$VAL/lund_undist/sparse_txt" \
  --output_type TXT >> "$VAL/lund_undist.log" 2>&1
"$PY" scripts/colmap_model_to_cameras.py "$VAL/lund_undist/sparse_txt" --output "$VAL/lund_cameras.txt"
"$PY" scripts/make_pose_pairs.py "$VAL/lund_cameras.txt" --names 'lund_(1[5-9]|2[01])' \
  --max-axis-angle 180 --model "$VAL/lund_undist/sparse_txt" --min-shared-points 15 \
  --output "$VAL/lund_val_pairs_with_gt.txt"
ls "$MV/lund/images" | grep -Ev 'lund_(1[5-9]|2[01])\.' > "$VAL/lund_train_views.txt"
"$PY" scripts/check_pose_pairs.py "$VAL/lund_val_pairs_with_gt.txt" "$VAL/lund_undist/images" | tail -1

echo "== cyprus"
mkdir -p "$VAL/cyprus_landscape"
for f in "$MV"/cyprus/images/*.jpg; do
  "$PY" -c "import cv2,sys; i=cv2.imread(sys.argv[1]); sys.exit(0 if i.shape[1] > i.shape[0] else 1)" "$f" &&
    ln -sf "$(realpath "$f")" "$VAL/cyprus_landscape/"
done
[ -f "$VAL/cyprus_landscape_sift/sparse/cameras.txt" ] ||
  "$RCM" sfm "$VAL/cyprus_landscape" --output "$VAL/cyprus_landscape_sift" --method colmap-sift \
    --threads 2 --overwrite
focal=$(awk '!/^#/ && NF {print $5; exit}' "$VAL/cyprus_landscape_sift/sparse/cameras.txt")
echo "cyprus: focal length of the landscape views $focal px"
[ -f "$VAL/cyprus_sift/sparse/images.txt" ] ||
  "$RCM" sfm "$MV/cyprus/images" --output "$VAL/cyprus_sift" --method colmap-sift \
    --camera "$focal" --camera-per-image --threads 2 --overwrite
"$PY" scripts/colmap_model_to_cameras.py "$VAL/cyprus_sift/sparse" --output "$VAL/cyprus_cameras.txt"
"$PY" scripts/make_pose_pairs.py "$VAL/cyprus_cameras.txt" --max-axis-angle 180 \
  --model "$VAL/cyprus_sift/sparse" --min-shared-points 30 --output "$VAL/cyprus_pairs_with_gt.txt"
"$PY" scripts/check_pose_pairs.py "$VAL/cyprus_pairs_with_gt.txt" "$MV/cyprus/images" | tail -1
echo "make_building_sets: $VAL/lund_val_pairs_with_gt.txt (images $VAL/lund_undist/images), $VAL/cyprus_pairs_with_gt.txt (images $MV/cyprus/images)"
