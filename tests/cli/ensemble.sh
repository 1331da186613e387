#!/usr/bin/env bash
# roadfuse ensemble on tiny 1-epoch models of a small synthetic set: one member equals its own
# `roadfuse eval` scores exactly, identical members give the member back (mean, max,
# logit_mean, vote), members trained at different image sizes are merged at full resolution,
# a cv-style run folder gives every fold, --bev and confidence write their parts, the same
# input gives the same report, and bad input is a clear error that writes nothing.
# Usage: ensemble.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/tiny_model.sh"

tiny_dataset 10 5
common=("${tiny[@]}" --set data.augment.mode=none --set train.epochs=1 --set eval.pictures=0)
train() {  # name config extra-args...
  local name="$1" config="$2"
  shift 2
  "$bin" --threads 2 train "$src/configs/demo/$config.json" "${common[@]}" "$@" --out "runs/$name" \
    > "train_$name.log" 2>&1 || { cat "train_$name.log"; fail "train $name"; }
}
train rgb single_rgb
train early early_rgb_adi
train early_big early_rgb_adi --set data.height=40 --set data.width=128
A=runs/rgb/best.safetensors
B=runs/early/best.safetensors
C=runs/early_big/best.safetensors

# A row of ensemble.csv: precision,recall,maxf,ap,iou of (view, category, row label).
csv_row() { awk -F, -v v="$2" -v c="$3" -v r="\"$4\"" '$1 == v && $2 == c && $3 == r {print $4","$5","$6","$7","$8}' "$1"; }

# One member: the ensemble is the member, which is what `roadfuse eval` reports.
"$bin" --threads 2 ensemble "$A" --out one > one.log 2>&1 || { cat one.log; fail "ensemble of one"; }
member=$(csv_row one/ensemble.csv perspective all rgb)
[ -n "$member" ] || { cat one/ensemble.csv; fail "no member row"; }
[ "$(csv_row one/ensemble.csv perspective all 'ensemble (mean)')" = "$member" ] || fail "one member: ensemble != member"
"$bin" --threads 2 eval "$A" --out ev > ev.log 2>&1 || { cat ev.log; fail "eval"; }
eval_maxf=$(awk '/"perspective"/{p=1} p && /"all"/{a=1} p && a && /"maxf"/{gsub(/[",]/, ""); print $2; exit}' ev/metrics.json)
[ "$(printf "%.6f" "$eval_maxf")" = "$(echo "$member" | cut -d, -f3)" ] || fail "member MaxF $member, eval $eval_maxf"
frames=$(ls ds/training/image_2 | wc -l)
pngs=$(ls one/*_road_*.png | wc -l)
[ "$pngs" -ge 1 ] && [ "$pngs" -lt "$frames" ] || fail "expected one merged PNG per test frame, got $pngs of $frames frames"
# PNG width and height: big-endian 32-bit words at bytes 16 and 20 (the IHDR chunk).
png_size() { od -An -tu1 -j16 -N8 "$1" | awk '{print ($1*16777216 + $2*65536 + $3*256 + $4) "x" ($5*16777216 + $6*65536 + $7*256 + $8)}'; }
size=$(png_size "one/$(ls one | grep -m1 _road_)")
[ "$size" = "208x64" ] || fail "merged PNG is $size, not the full 208x64"
echo "ok: an ensemble of one member is that member, as eval scores it"

# Identical members give the member back (vote at the member's MaxF threshold: its PRE, REC, MaxF):
# copies of one checkpoint (the same file twice is refused, below).
B_dir=$(dirname "$B")
for copy in copy1 copy2; do mkdir -p "$copy" && cp "$B" "$copy/best.safetensors"; done
for method in mean max logit_mean vote; do
  "$bin" --threads 2 ensemble "$B" copy1/best.safetensors copy2/best.safetensors --method "$method" --no-maps --out "same_$method" > "same_$method.log" 2>&1 \
    || { cat "same_$method.log"; fail "ensemble of identical members, $method"; }
  m=$(csv_row "same_$method/ensemble.csv" perspective all "$(basename "$B_dir")" | head -1)
  e=$(csv_row "same_$method/ensemble.csv" perspective all "ensemble ($method)")
  [ -n "$m" ] || { cat "same_$method/ensemble.csv"; fail "$method: no member row"; }
  if [ "$method" = vote ]; then m=$(echo "$m" | cut -d, -f1-3); e=$(echo "$e" | cut -d, -f1-3); fi
  [ "$m" = "$e" ] || fail "$method of identical members: ensemble $e, member $m"
done
[ -z "$(ls same_mean/*.png 2>/dev/null)" ] || fail "--no-maps wrote maps"
echo "ok: identical members give the member back"

# Members trained at different sizes (and with different inputs) merge at full resolution; weighted
# takes the validation MaxF as weights; confidence writes its indices; --bev its BEV maps and table.
"$bin" --threads 2 ensemble "$A" "$B" "$C" --method weighted --bev --out mixed > mixed.log 2>&1 \
  || { cat mixed.log; fail "ensemble of mixed sizes"; }
grep -q "^| early_big |" mixed/ensemble.md || fail "mixed: no early_big member row"
grep -q "bird's-eye view" mixed/ensemble.md || fail "mixed --bev: no BEV table"
[ "$(ls mixed/bev/*_road_*.png | wc -l)" = "$pngs" ] || fail "mixed --bev: expected $pngs BEV maps"
grep -q '"weight"' mixed/ensemble.json || fail "weighted: no weights in the report"
"$bin" --threads 2 ensemble "$A" "$B" --method confidence --kernel-size 3 --alpha 0.2 --bev --no-maps --out conf \
  > conf.log 2>&1 || { cat conf.log; fail "confidence"; }
grep -q "Confidence indices (kernel_size 3, alpha 0.2" conf/ensemble.md || fail "confidence: no indices table"
grep -q '"mean_i1"' conf/ensemble.json || fail "confidence: no I1 in the json"
echo "ok: mixed sizes, weighted, confidence and --bev"

# A cv-style run folder: every fold, then the members' mean.
mkdir -p cv
ln -s "$work/runs/early" cv/fold_0
ln -s "$work/runs/early_big" cv/fold_1
"$bin" --threads 2 ensemble --run cv --no-maps > cv.log 2>&1 || { cat cv.log; fail "ensemble --run"; }
for row in fold_0 fold_1 "mean of members" "ensemble (mean)"; do
  grep -q "^| $row |" cv/ensemble_mean/ensemble.md || fail "--run: no '$row' row"
done
"$bin" --threads 2 ensemble --run cv --no-maps --out again > again.log 2>&1 || { cat again.log; fail "second --run"; }
cmp -s cv/ensemble_mean/ensemble.json again/ensemble.json || fail "the same members gave another report"
echo "ok: --run of a cv folder merges its folds, deterministically"

# A fold the cv config has but the folder lacks (deleted, or never finished) is refused by name;
# --allow-partial goes on without it and says so. The same checkpoint twice is refused.
mkdir -p partial
ln -s "$work/runs/early" partial/fold_0
echo '{"data": {"folds": 2}}' > partial/config.resolved.json
if "$bin" ensemble --run partial --no-maps > partial.log 2>&1; then fail "a cv run missing fold_1 was merged"; fi
grep -q "partial/fold_1 (missing" partial.log || { cat partial.log; fail "the missing fold is not named"; }
"$bin" --threads 2 ensemble --run partial --allow-partial --no-maps > partial_ok.log 2>&1 \
  || { cat partial_ok.log; fail "--allow-partial"; }
grep -q "leaving out" partial_ok.log || { cat partial_ok.log; fail "--allow-partial: no warning"; }
grep -q "^| fold_0 |" partial/ensemble_mean/ensemble.md || fail "--allow-partial: fold_0 is not a member"
if "$bin" ensemble "$A" "$A" --no-maps --out twice > twice.log 2>&1; then fail "one member given twice was accepted"; fi
grep -q "given twice" twice.log || { cat twice.log; fail "no clear message for a member given twice"; }
echo "ok: a missing fold is an error, --allow-partial leaves it out, a member twice is refused"

# --split val: the originals of the members' validation split (the same frames for two plain
# train runs of one split); a cv run's folds share none, which is said.
"$bin" --threads 2 ensemble "$A" "$B" --split val --no-maps --out val > val.log 2>&1 || { cat val.log; fail "ensemble --split val"; }
grep -q "validation frames" val/ensemble.md || fail "--split val: the report does not say validation"
[ "$(grep -c '"split": "val"' val/ensemble.json)" = 1 ] || fail "--split val: not in the json"
"$bin" --threads 2 cv "$src/configs/demo/single_rgb.json" "${common[@]}" \
  --set data.folds=2 --out realcv > realcv.log 2>&1 || { cat realcv.log; fail "cv of 2 folds"; }
"$bin" --threads 2 ensemble --run realcv --no-maps > realcv_ens.log 2>&1 || { cat realcv_ens.log; fail "ensemble of a real cv run"; }
grep -q "^| fold_1 |" realcv/ensemble_mean/ensemble.md || fail "the real cv run's fold_1 is not a member"
if "$bin" ensemble --run realcv --split val --no-maps --out cv_val > cv_val.log 2>&1; then fail "val of cv folds was accepted"; fi
grep -q "validate on different frames" cv_val.log || { cat cv_val.log; fail "no clear message for val of cv folds"; }
echo "ok: --split val"

# predict with several checkpoints writes the same merged maps as ensemble (the frames read
# fresh instead of from the cache); vote reads each member's threshold from its metrics.json.
"$bin" --threads 2 ensemble "$A" "$B" --method logit_mean --out ens_lm > ens_lm.log 2>&1 || { cat ens_lm.log; fail "ensemble logit_mean"; }
"$bin" --threads 2 predict "$A" "$B" --method logit_mean --kitti ds --split training --out pred_lm > pred_lm.log 2>&1 \
  || { cat pred_lm.log; fail "predict of two members"; }
[ "$(ls pred_lm/*_road_*.png | wc -l)" = "$frames" ] || fail "predict wrote $(ls pred_lm/*_road_*.png | wc -l) maps for $frames frames"
for f in ens_lm/*_road_*.png; do
  cmp -s "$f" "pred_lm/$(basename "$f")" || fail "predict's merged $(basename "$f") differs from ensemble's"
done
"$bin" --threads 2 predict "$A" "$B" --method vote --kitti ds --split training --out pred_vote > pred_vote.log 2>&1 \
  || { cat pred_vote.log; fail "predict vote"; }
mkdir -p loose && cp "$A" loose/a.safetensors
if "$bin" predict loose/a.safetensors "$B" --method vote --kitti ds --split training --out bad_vote > bad_vote.log 2>&1; then
  fail "vote without a threshold was accepted"
fi
grep -q "loose/a.safetensors" bad_vote.log && grep -q -- "--thresholds" bad_vote.log || { cat bad_vote.log; fail "no clear threshold error"; }
"$bin" --threads 2 predict loose/a.safetensors "$B" --method vote --thresholds 128,100 --kitti ds --split training \
  --out pred_vote2 > pred_vote2.log 2>&1 || { cat pred_vote2.log; fail "predict vote --thresholds"; }
if "$bin" predict loose/a.safetensors "$B" --method vote --thresholds 127.5,100 --kitti ds --split training \
     --out bad_thr > bad_thr.log 2>&1; then fail "a fractional threshold was accepted"; fi
grep -q "not a byte" bad_thr.log || { cat bad_thr.log; fail "no clear message for a fractional threshold"; }
echo "ok: predict merges several checkpoints as ensemble does"

# KITTI submission: predict --bev writes the server's BEV images; scored as BEV predictions they
# give what scoring the perspective maps with --bev gives.
"$bin" --threads 2 predict "$B" --kitti ds --split training --bev --out sub > sub.log 2>&1 || { cat sub.log; fail "predict --bev"; }
[ "$(ls sub/bev/*_road_*.png | wc -l)" = "$frames" ] || fail "predict --bev wrote $(ls sub/bev | wc -l) BEV images for $frames frames"
[ "$(png_size "sub/bev/$(ls sub/bev | head -1)")" = "400x800" ] || fail "BEV image is not the devkit's 400x800 grid"
"$bin" score --pred sub --kitti ds --bev --out s_persp.json > s1.log 2>&1 || { cat s1.log; fail "score --bev"; }
"$bin" score --pred sub/bev --kitti ds --bev-pred --out s_bev.json > s2.log 2>&1 || { cat s2.log; fail "score --bev-pred"; }
bev_section() { awk '/^  "bev": \{/{on=1} on{print} on && /^  \},?$/{exit}' "$1"; }
[ -n "$(bev_section s_bev.json)" ] || { cat s_bev.json; fail "no bev section"; }
[ "$(bev_section s_persp.json)" = "$(bev_section s_bev.json)" ] || fail "the BEV images score differently from the perspective maps in BEV"
echo "ok: predict --bev writes what score --bev scores"

# Bad input: named, non-zero, nothing written.
if "$bin" ensemble "$A" runs/nope/best.safetensors --out bad1 > bad1.log 2>&1; then fail "a missing member was accepted"; fi
grep -q "runs/nope/best.safetensors" bad1.log || { cat bad1.log; fail "the missing member is not named"; }
head -c 100 "$A" > truncated.safetensors
if "$bin" ensemble "$A" truncated.safetensors --out bad2 > bad2.log 2>&1; then fail "a corrupt member was accepted"; fi
grep -q "truncated.safetensors" bad2.log || { cat bad2.log; fail "the corrupt member is not named"; }
if "$bin" ensemble "$A" --method median --out bad3 > bad3.log 2>&1; then fail "an unknown method was accepted"; fi
grep -q "mean, weighted, max, logit_mean, vote, confidence" bad3.log || { cat bad3.log; fail "the valid methods are not listed"; }
# --bev on a dataset whose calibs lack Tr_cam_to_road: an error naming a calib, nothing written.
cp -r ds ds_nobev
sed -i '/^Tr_cam_to_road/d' ds_nobev/training/calib/*.txt
if "$bin" ensemble "$A" --bev --set data.root="$work/ds_nobev" --out bad4 > bad4.log 2>&1; then fail "--bev without Tr_cam_to_road was accepted"; fi
grep -q "Tr_cam_to_road" bad4.log && grep -q "ds_nobev/training/calib/" bad4.log || { cat bad4.log; fail "no clear --bev error"; }
[ ! -e bad1 ] && [ ! -e bad2 ] && [ ! -e bad3 ] && [ ! -e bad4 ] || fail "a refused ensemble wrote its output folder"
echo "ok: bad members and methods are refused"
