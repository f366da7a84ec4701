#!/usr/bin/env bash
# The validation suite of models/MODEL_CARD.md ("Choosing a model") for one
# set of weights, with their own defaults, RANSAC seeds 0-4 pooled:
#   scripts/validate_model.sh WEIGHTS OUT_DIR [METHOD]
# METHOD: rcm (default), rcm-lite, or a baseline (sift, orb, akaze; WEIGHTS is
# then ignored: pass -). Writes OUT_DIR/<set>.json, one per set, which
# scripts/pick_model.py reads. Needs the sets made as in docs/eval.md:
#   VAL (default ../val): viewpoint/, scale/, illumination/ (rcm synth-pairs)
#   and buddha_pairs_with_gt.txt (scripts/make_pose_pairs.py), and the building
#   sets lund_val_pairs_with_gt.txt + lund_undist/images and cyprus_pairs_with_gt.txt
#   (scripts/make_building_sets.sh)
#   RCM_SHARED_DIR (default ../shared)
# Extra flags for every `rcm eval` (e.g. --max-fine-std 0.8) go in RCM_EVAL_FLAGS.
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: $0 WEIGHTS OUT_DIR [METHOD]" >&2; exit 2; }
WEIGHTS=$1 OUT=$2 METHOD=${3:-rcm}
RCM=${RCM:-build/tools/rcm}
VAL=${VAL:-../val}
SHARED=${RCM_SHARED_DIR:-../shared}
for f in "$VAL/viewpoint" "$VAL/scale" "$VAL/illumination" "$VAL/buddha_pairs_with_gt.txt" \
         "$VAL/lund_val_pairs_with_gt.txt" "$VAL/lund_undist/images" "$VAL/cyprus_pairs_with_gt.txt"; do
  [ -e "$f" ] || { echo "$0: $f is missing (make the sets as in docs/eval.md)" >&2; exit 1; }
done
mkdir -p "$OUT"
W=()
case $METHOD in rcm|rcm-lite) W=(--weights "$WEIGHTS") ;; esac
# shellcheck disable=SC2206
EXTRA=(${RCM_EVAL_FLAGS:-})
run() {  # run NAME eval-args...
  local name=$1; shift
  if [ -s "$OUT/$name.json" ]; then echo "$name: kept $OUT/$name.json"; return; fi
  # Per-pair results (seconds included: medians) beside the summary; --resume
  # carries an interrupted set on from the pairs it had done.
  "$RCM" eval "$@" --method "$METHOD" "${W[@]}" --seeds 5 "${EXTRA[@]}" --json "$OUT/$name.json.tmp" \
    --results "$OUT/$name.results.jsonl" --resume > "$OUT/$name.txt"
  mv "$OUT/$name.json.tmp" "$OUT/$name.json"
  echo "$name: $(tail -n +1 "$OUT/$name.txt" | grep -m1 "$METHOD" || true)"
}
for kind in viewpoint scale illumination; do run "$kind" homography "$VAL/$kind"; done
run real_homography homography "$SHARED/data/homography"
run buddha pose "$VAL/buddha_pairs_with_gt.txt" "$SHARED/data/multiview/buddha/images"
run strecha pose "$SHARED/data/pose/strecha_entry_p10/pairs_with_gt.txt" \
  "$SHARED/data/pose/strecha_entry_p10/images"
run lund pose "$VAL/lund_val_pairs_with_gt.txt" "$VAL/lund_undist/images"
run cyprus pose "$VAL/cyprus_pairs_with_gt.txt" "$SHARED/data/multiview/cyprus/images"
