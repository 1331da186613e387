#!/usr/bin/env bash
# The ego-lane task (data.target "lane"): a tiny lane model is cross-validated on the um frames of
# a small synthetic set and scored as category um_lane in every report; predict writes the
# server's um_lane_* files (perspective and BEV), which score --target lane reads back; a lane run
# on a dataset without um frames, or with a um_lane file missing, is an error naming the file.
# Usage: lane.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/tiny_model.sh"

tiny_dataset 24 3  # 8 um, 8 umm, 8 uu frames
n_um=$(ls ds/training/gt_image_2/um_lane_*.png | wc -l)
[ "$n_um" -eq 8 ] || fail "synth wrote $n_um um_lane files, expected one per um frame (8)"
[ -z "$(ls ds/training/gt_image_2/ | grep -E '^(umm|uu)_lane_')" ] || fail "synth wrote lane GT for umm/uu frames"

config="$src/configs/demo/lane_early_rgb_adi.json"
common=("${tiny[@]}" --set data.folds=2 --set data.augment.copies=1 --set train.epochs=2
        --set train.log_every=1 --set eval.pictures=1)
"$bin" --threads 2 cv "$config" "${common[@]}" --out cv > cv.log 2>&1 || { cat cv.log; fail "lane cv exited non-zero"; }

# Splits, folds and the test set hold um frames only: 8 of them, 2 (round(89 * 8 / 289)) in test.
splits=$(ls cache/*/splits.json)
[ "$(echo "$splits" | wc -l)" -eq 1 ] || fail "expected one cache, found: $splits"
grep -qE '"(umm|uu)_[0-9]{6}"' "$splits" && fail "the lane splits hold a umm/uu frame: $(cat "$splits")"
n_test=$(tr -d ' \n' < "$splits" | grep -o '"test":\[[^]]*\]' | grep -o 'um_[0-9]*' | wc -l)
[ "$n_test" -eq 2 ] || fail "the lane test set has $n_test frames, expected 2: $(cat "$splits")"
grep -q '"category": "um_lane"' cache/*/index.json || fail "cache samples are not of category um_lane"

# Category um_lane wherever the road reports have um, umm and uu; no road category appears.
grep -q "^## um_lane, perspective view" cv/report.md || fail "report.md lacks the um_lane perspective table"
grep -q "^## um_lane, bird's-eye view" cv/report.md || fail "report.md lacks the um_lane BEV table"
grep -qE "^## (um|umm|uu), " cv/report.md && fail "report.md has a road category table"
grep -q "um_lane" cv/report.csv || fail "report.csv lacks um_lane"
grep -q '"um_lane"' cv/report.json || fail "report.json lacks um_lane"
grep -q "um_lane" cv/report.html || fail "report.html lacks um_lane"
grep -q '"um_lane"' cv/fold_0/metrics.json || fail "fold 0 metrics lack um_lane"
grep -qE '"(um|umm|uu)":' cv/fold_0/metrics.json && fail "fold 0 metrics have a road category"
grep -q '"target": "lane"' cv/config.resolved.json || fail "the resolved config lacks data.target"
cut -d, -f1,2 cv/fold_0/per_frame.csv | tail -n +2 | grep -vqE '^um_[0-9]{6},um_lane$' \
  && fail "per_frame.csv has a frame that is not um / um_lane: $(cat cv/fold_0/per_frame.csv)"
maxf=$(grep -A 4 "^## um_lane, perspective view" cv/report.md | tail -1)
echo "$maxf" | grep -qE "^\| lane_early_rgb_adi( \(degenerate\))? \|" || fail "the lane run is not named lane_early_rgb_adi: $maxf"
echo "ok: lane cv on the um frames, report row: $maxf"

# predict: the server's names (um_lane_*, um frames only), in perspective and BEV.
"$bin" --threads 2 predict --run cv --fold 0 --kitti ds --split training --bev --out pred > pred.log 2>&1 \
  || { cat pred.log; fail "lane predict failed"; }
[ "$(ls pred/um_lane_*.png | wc -l)" -eq 8 ] || fail "predict wrote $(ls pred/um_lane_*.png | wc -l) um_lane maps, expected 8"
[ "$(ls pred/bev/um_lane_*.png | wc -l)" -eq 8 ] || fail "predict wrote no 8 BEV um_lane maps"
[ -z "$(ls pred pred/bev | grep -E '_road_|^umm_|^uu_')" ] || fail "lane predict wrote road or umm/uu files: $(ls pred)"
"$bin" score --target lane --pred pred --kitti ds --bev --out score.json > score.log 2>&1 || { cat score.log; fail "score --target lane failed"; }
grep -q "^um_lane " score.log || fail "score --target lane lacks the um_lane row: $(cat score.log)"
grep -qE '"(um|umm|uu)":' score.json && fail "score --target lane scored a road category"
"$bin" score --target lane --pred pred/bev --kitti ds --bev-pred > score_bev.log 2>&1 || { cat score_bev.log; fail "score --bev-pred --target lane failed"; }
grep -q "^um_lane " score_bev.log || fail "BEV lane score lacks um_lane"
# The road files are not lane predictions: a road score of this folder misses them by name.
"$bin" score --pred pred --kitti ds > road_score.log 2>&1 && fail "road score of lane predictions passed"
grep -q "pred/um_road_000000.png: missing prediction" road_score.log || fail "road score error: $(cat road_score.log)"
echo "ok: predict writes um_lane_* (and bev/), score --target lane reads them"

# Config errors.
"$bin" train "$config" "${common[@]}" --set data.target=lanes --out bad > bad.log 2>&1 && fail "data.target=lanes passed"
grep -q "data.target" bad.log || fail "an unknown target's error does not name data.target: $(cat bad.log)"
# A dataset without um frames.
mkdir -p noum/training
cp -r ds/training/. noum/training/
find noum/training -name 'um_*' -delete
"$bin" train "$config" "${common[@]}" --set data.root="$work/noum" --out bad2 > bad2.log 2>&1 && fail "lane on a dataset without um frames passed"
grep -q "noum/training/image_2: no um frame" bad2.log || fail "no-um error: $(cat bad2.log)"
# A um frame without its um_lane file.
mkdir -p nolane/training
cp -r ds/training/. nolane/training/
rm nolane/training/gt_image_2/um_lane_000005.png
"$bin" train "$config" "${common[@]}" --set data.root="$work/nolane" --set data.cache_dir="$work/cache2" --out bad3 > bad3.log 2>&1 \
  && fail "lane with a missing um_lane file passed"
grep -q "nolane/training/gt_image_2/um_lane_000005.png: ego-lane ground truth of frame um_000005 not found" bad3.log \
  || fail "missing lane GT error: $(cat bad3.log)"
echo "ok: config errors name data.target, the image folder and the missing file"
