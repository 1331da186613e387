#!/usr/bin/env bash
# A tiny end-to-end cycle on a small synthetic set: cv trains, checkpoints, evaluates and
# reports; eval, predict and score work on its checkpoint; a second cv run skips finished folds.
# Usage: train_cycle.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/tiny_model.sh"

tiny_dataset 12 3
common=("${tiny[@]}" --set data.folds=2 --set data.augment.copies=2 --set train.epochs=2
        --set train.log_every=1 --set eval.pictures=1)
"$bin" --threads 2 cv "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --out cv > cv.log 2>&1 \
  || { cat cv.log; fail "cv exited non-zero"; }

for f in cv/report.md cv/report.csv cv/report.json cv/config.resolved.json \
         cv/fold_0/best.safetensors cv/fold_0/last.safetensors \
         cv/fold_0/metrics.json cv/fold_0/metrics.jsonl cv/fold_0/metrics.csv \
         cv/fold_1/metrics.json cv/fold_0/pictures/pr_curve.png; do
  [ -s "$f" ] || fail "missing $f"
done
# The last model's optimizer state: one file, tagged with the step it was saved at.
n=$(ls cv/fold_0/last.optim.step*.safetensors | wc -l)
[ "$n" -eq 1 ] || fail "expected one last.optim.step*.safetensors in cv/fold_0, found $n"
grep -q "early_rgb_adi" cv/report.md || fail "report.md lacks the model row"
grep -q "MaxF" cv/report.md || fail "report.md lacks MaxF"
# The synthetic calib has Tr_cam_to_road and the demo scores in bird's-eye view too.
grep -q "bird's-eye view" cv/report.md || fail "report.md lacks the bird's-eye view tables"
grep -q '"bev"' cv/fold_0/metrics.json || fail "fold 0 metrics lack the bird's-eye view"
# Per-frame scores in both views, the counts behind them, and the paper table.
for f in cv/fold_0/per_frame.csv cv/fold_1/per_frame_counts.json cv/report.tex; do [ -s "$f" ] || fail "missing $f"; done
head -1 cv/fold_0/per_frame.csv | grep -q "^frame,category,view,threshold,tp,fp,fn,positives,f1_pct,precision_pct,recall_pct$" \
  || fail "per_frame.csv has another header"
grep -q ",perspective," cv/fold_0/per_frame.csv && grep -q ",bev," cv/fold_0/per_frame.csv \
  || fail "per_frame.csv lacks a view"
grep -q '\\toprule' cv/report.tex || fail "report.tex lacks the booktabs rules"
echo "ok: cv wrote checkpoints, logs, pictures and the report"

# An attention-fusion model draws its spatial gate for each picture frame.
"$bin" --threads 2 train "$src/configs/demo/attention_rgb_adi.json" "${common[@]}" --set train.epochs=1 \
  --fold 0 --out att > att.log 2>&1 || { cat att.log; fail "attention train failed"; }
n=$(ls att/pictures/*_gates.png 2>/dev/null | wc -l)
[ "$n" -eq 1 ] || fail "attention train wrote $n gate pictures, expected 1 (eval.pictures=1)"
[ -z "$(ls cv/fold_0/pictures/*_gates.png 2>/dev/null)" ] || fail "early fusion wrote gate pictures"
"$bin" summary "$src/configs/demo/attention_rgb_adi.json" > att_summary.txt || fail "summary of attention failed"
grep -q "attention.enc.0.rgb.spatial" att_summary.txt || fail "summary lacks the spatial gates"
echo "ok: attention fusion trains, draws its gates and is summarised"

# Re-running skips the finished folds and leaves the checkpoints untouched.
before=$(sha256sum cv/fold_0/best.safetensors)
"$bin" cv "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --out cv > cv2.log 2>&1 || fail "second cv failed"
grep -q "already finished" cv2.log || { cat cv2.log; fail "second cv did not skip finished folds"; }
[ "$before" = "$(sha256sum cv/fold_0/best.safetensors)" ] || fail "second cv rewrote a finished fold"
echo "ok: a second cv skips finished folds"

# The same folder with another data config (the demo's ADI is "log"; this asks for "linear") is
# refused, naming the key, before anything is trained, scored or written: its models would be
# scored on inputs they were not trained on. Another training recipe is refused too: a finished
# 2-epoch fold would otherwise be "resumed" to 3 epochs on a schedule it never had (or, asked for
# 1, re-scored and filed as a 1-epoch run). Changing only data.root still continues.
reports=$(sha256sum cv/report.md cv/fold_0/metrics.json cv/fold_1/metrics.json cv/fold_0/best.safetensors)
for change in data.lidar.adi_scale=linear train.epochs=3 train.epochs=1 train.lr=0.01; do
  log="refused_${change%%=*}_${change#*=}.log"
  set +e
  "$bin" cv "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --set "$change" --out cv > "$log" 2>&1
  status=$?
  set -e
  [ $status -ne 0 ] || { cat "$log"; fail "cv over a folder trained with another $change was accepted"; }
  grep -q "cv/fold_0: holds a run trained with another ${change%%.*} config (${change%%=*}: " "$log" ||
    { cat "$log"; fail "the refusal of $change does not name the folder and the key"; }
  [ "$reports" = "$(sha256sum cv/report.md cv/fold_0/metrics.json cv/fold_1/metrics.json cv/fold_0/best.safetensors)" ] ||
    fail "the refused cv ($change) changed the folder"
done
grep -q '(data.lidar.adi_scale: "log" there, "linear" now)' refused_data.lidar.adi_scale_linear.log ||
  { cat refused_data.lidar.adi_scale_linear.log; fail "the refusal does not say both values"; }
# How a run runs (threads, log lines) and how it is scored (eval) may change.
"$bin" --threads 1 cv "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --set train.threads=1 \
  --set train.log_every=5 --set eval.pictures=0 --out cv > cv6.log 2>&1 ||
  { cat cv6.log; fail "cv with other threads, log_every and pictures was refused"; }
cp -r ds ds_moved
"$bin" cv "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --set data.root="$work/ds_moved" \
  --out cv > cv4.log 2>&1 || { cat cv4.log; fail "cv with the dataset moved was refused"; }
echo "ok: a cv folder of another data or training config is refused; a moved dataset, other threads or pictures are not"

"$bin" eval cv/fold_0/best.safetensors --out ev > ev.log 2>&1 || { cat ev.log; fail "eval failed"; }
[ -s ev/metrics.json ] || fail "eval wrote no metrics.json"
grep -q '"all"' ev/metrics.json || fail "eval metrics lack the pooled category"
echo "ok: eval"

"$bin" predict cv/fold_0/best.safetensors --kitti ds --split training --out pred > pr.log 2>&1 \
  || { cat pr.log; fail "predict failed"; }
n=$(ls pred/*_road_*.png | wc -l)
[ "$n" -eq 12 ] || fail "predict wrote $n PNGs, expected 12"
"$bin" score --pred pred --kitti ds > score.log 2>&1 || { cat score.log; fail "score failed"; }
grep -q "all" score.log || fail "score printed no pooled row"
echo "ok: predict and score"

# A checkpoint of another architecture is refused with a clear message.
if "$bin" train "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --set model.base=8 \
     --fold 0 --out cv/fold_0 --resume > arch.log 2>&1; then
  fail "resuming with another architecture succeeded"
fi
grep -qi "different architecture" arch.log || { cat arch.log; fail "no architecture message"; }
echo "ok: a checkpoint of another architecture is refused"
echo "all checks passed"
