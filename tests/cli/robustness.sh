#!/usr/bin/env bash
# roadfuse robustness on three tiny 1-epoch models (single RGB, single ADI, early RGB+ADI) of a
# small synthetic set: one row per model, one column per corruption, "n/a" where a model lacks
# the input; the clean column and every severity-0 cell equal what `roadfuse eval` reports;
# bad corruption names and severities are clear errors.
# Usage: robustness.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/tiny_model.sh"

tiny_dataset 10 5
common=("${tiny[@]}" --set data.augment.mode=none --set train.epochs=1 --set eval.pictures=0)
for model in single_rgb single_adi early_rgb_adi; do
  "$bin" --threads 2 train "$src/configs/demo/$model.json" "${common[@]}" --out "runs/$model" \
    > "train_$model.log" 2>&1 || { cat "train_$model.log"; fail "train $model"; }
done

# Robust training (data.augment.corruptions, modality_dropout) runs after the cache: the same
# cache folder serves it, and the model it trains differs from the plain one.
caches_before=$(ls cache | wc -l)
"$bin" --threads 2 train "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --out runs/early_robust \
  --set 'data.augment.corruptions=["night","shadow","camera_missing","lidar_missing"]' \
  --set data.augment.corruption_probability=0.8 --set data.augment.modality_dropout=0.3 \
  > train_robust.log 2>&1 || { cat train_robust.log; fail "robust training"; }
[ "$(ls cache | wc -l)" = "$caches_before" ] || fail "robust training built another cache"
[ "$(sha256sum < runs/early_robust/best.safetensors)" != "$(sha256sum < runs/early_rgb_adi/best.safetensors)" ] \
  || fail "robust training trained the same model as plain training"
if "$bin" train "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --out runs/bad \
     --set 'data.augment.corruptions=["fog"]' > bad_fog.log 2>&1; then
  fail "a corruption that needs raw inputs was accepted for training"
fi
grep -q 'data.augment.corruptions\[0\]: unknown corruption' bad_fog.log || { cat bad_fog.log; fail "no clear error for fog"; }
echo "ok: robust training after the cache"

corruptions=night,camera_missing,beam_reduction,lidar_missing,misalignment
"$bin" --threads 2 robustness runs/single_rgb/best.safetensors runs/single_adi/best.safetensors \
  runs/early_rgb_adi/best.safetensors --corruptions "$corruptions" --severities 0,1,5 --out rob \
  > rob.log 2>&1 || { cat rob.log; fail "robustness exited non-zero"; }
for f in rob/robustness.md rob/robustness.csv rob/robustness.json rob/heatmap.png rob/contact_sheet.png; do
  [ -s "$f" ] || fail "missing $f"
done

# The first MaxF table: a header with every corruption, then one row per model.
table=$(awk '/^## MaxF, perspective view/{on=1; next} on && /^\|/{print} on && /^$/ && seen{exit} on && /^\|/{seen=1}' rob/robustness.md)
header=$(echo "$table" | head -1)
for c in ${corruptions//,/ }; do
  echo "$header" | grep -q "| $c |" || fail "table header lacks $c: $header"
done
[ "$(echo "$table" | tail -n +3 | wc -l)" -eq 3 ] || { echo "$table"; fail "expected 3 model rows"; }
row() { echo "$table" | grep "^| $1 |"; }
cell() { row "$1" | awk -F'|' -v col="$2" '{gsub(/ /, "", $col); print $col}'; }
# Columns: 2 model, 3 inputs, 4 clean, 5 night, 6 camera_missing, 7 beam_reduction, 8 lidar_missing, 9 misalignment.
for col in 7 8 9; do [ "$(cell single_rgb $col)" = "n/a" ] || fail "single_rgb column $col is not n/a"; done
for col in 5 6; do [ "$(cell single_adi $col)" = "n/a" ] || fail "single_adi column $col is not n/a"; done
[ "$(cell single_rgb 5)" != "n/a" ] || fail "single_rgb has no night score"
[ "$(cell single_adi 7)" != "n/a" ] || fail "single_adi has no beam_reduction score"
if row early_rgb_adi | grep -q "n/a"; then fail "early_rgb_adi has an n/a cell: $(row early_rgb_adi)"; fi
echo "ok: one row per model, one column per corruption, n/a where an input is missing"

# Clean MaxF (perspective) equals roadfuse eval's; every severity-0 cell equals the clean one.
for model in single_rgb single_adi early_rgb_adi; do
  "$bin" --threads 2 eval "runs/$model/best.safetensors" --bev --out "ev_$model" > "ev_$model.log" 2>&1 \
    || { cat "ev_$model.log"; fail "eval $model"; }
  for view in perspective bev; do
    eval_maxf=$(awk -v v="\"$view\"" 'index($0, v){p=1} p && /"all"/{a=1} p && a && /"maxf"/{gsub(/[",]/, ""); print $2; exit}' \
                "ev_$model/metrics.json")
    [ -n "$eval_maxf" ] || fail "$model: no $view MaxF in eval's metrics.json"
    eval_maxf=$(printf "%.6f" "$eval_maxf")
    clean=$(awk -F, -v m="$model" -v v="$view" '$1 == m && $3 == v && $4 == "clean" {print $6}' rob/robustness.csv)
    [ "$clean" = "$eval_maxf" ] || fail "$model: robustness clean $view MaxF $clean, eval $eval_maxf"
    awk -F, -v m="$model" -v v="$view" -v clean="$clean" \
      '$1 == m && $3 == v && $5 == "0" && $6 != "n/a" && $6 != clean {bad=1; print} END {exit bad}' \
      rob/robustness.csv || fail "$model: a severity-0 $view cell differs from clean"
  done
done
# A missing camera leaves nothing for single RGB to see: it is no longer the clean score.
rgb_missing=$(awk -F, '$1 == "single_rgb" && $3 == "perspective" && $4 == "camera_missing" && $5 == "5" {print $6}' rob/robustness.csv)
rgb_clean=$(awk -F, '$1 == "single_rgb" && $3 == "perspective" && $4 == "clean" {print $6}' rob/robustness.csv)
[ "$rgb_missing" != "$rgb_clean" ] || fail "camera_missing did not change single_rgb's MaxF"
echo "ok: clean and severity 0 equal roadfuse eval"

# --run over an ablate-style folder (<model>/fold_0/best.safetensors) with --fold 0 finds every
# model at that fold; a fold the run does not have is refused.
mkdir -p grid/single_rgb grid/single_adi
ln -s "$work/runs/single_rgb" grid/single_rgb/fold_0
ln -s "$work/runs/single_adi" grid/single_adi/fold_0
if "$bin" robustness --run grid --fold 5 --corruptions night --severities 1 > fold5.log 2>&1; then
  fail "robustness --fold 5 of a one-fold run was accepted"
fi
grep -q -- "--fold 5: the run has folds 0..0" fold5.log || { cat fold5.log; fail "--fold 5: no clear message"; }
if "$bin" robustness --run grid --fold -1 --corruptions night > fold_neg.log 2>&1; then fail "--fold -1 was accepted"; fi
"$bin" --threads 2 robustness --run grid --fold 0 --corruptions night --severities 1 --no-bev \
  > rob_run.log 2>&1 || { cat rob_run.log; fail "robustness --run failed"; }
grep -q "^| single_rgb |" grid/robustness/robustness.md || fail "--run lacks the single_rgb row"
grep -q "^| single_adi |" grid/robustness/robustness.md || fail "--run lacks the single_adi row"
# The same seed and thread count give the same report.
"$bin" --threads 2 robustness --run grid --fold 0 --corruptions night --severities 1 --no-bev --out again \
  > again.log 2>&1 || { cat again.log; fail "second robustness --run failed"; }
cmp -s grid/robustness/robustness.json again/robustness.json || fail "a second run gave another report"
echo "ok: --run scores every model of a run folder"

# Bad input: clear errors listing the valid values, non-zero exit, nothing written.
if "$bin" robustness runs/single_rgb/best.safetensors --corruptions night,snow --out bad1 > bad1.log 2>&1; then
  fail "an unknown corruption was accepted"
fi
grep -q 'unknown corruption "snow"' bad1.log || { cat bad1.log; fail "no unknown-corruption message"; }
grep -q "beam_reduction" bad1.log || fail "the message does not list the valid corruptions"
if "$bin" robustness runs/single_rgb/best.safetensors --severities 1-6 --out bad2 > bad2.log 2>&1; then
  fail "severity 6 was accepted"
fi
grep -q "0..5" bad2.log || { cat bad2.log; fail "no severity range in the message"; }
[ ! -e bad1 ] && [ ! -e bad2 ] || fail "a refused run wrote its output folder"
echo "ok: bad corruption names and severities are refused"
