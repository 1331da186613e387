#!/usr/bin/env bash
# Where each number came from, end to end: a tiny cv records the provenance (eval/provenance.h)
# in report.json, report.md's last block, each fold's metrics.json and every checkpoint; the
# commit is `git rev-parse HEAD` of the source tree; the config fingerprint stays when only
# train.threads changes and moves with a training value. Training writes TensorBoard files into
# each fold's tb/ (when the build has protobuf), and cv's progress lines carry the overall ETA.
# Usage: provenance.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"

"$bin" synth --out ds --frames 12 --seed 3 --width 208 --height 64 >/dev/null
common=(--set data.root="$work/ds" --set data.cache_dir="$work/cache" --set data.height=32
        --set data.width=96 --set data.folds=2 --set data.augment.copies=2 --set model.base=4
        --set model.depth=2 --set train.epochs=2 --set train.log_every=1 --set eval.pictures=0)
before=$(date -u +%Y-%m-%dT%H:%M:%SZ)
"$bin" --threads 2 cv "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --out cv > cv.log 2>&1 \
  || { cat cv.log; fail "cv exited non-zero"; }
after=$(date -u +%Y-%m-%dT%H:%M:%SZ)

# field FILE KEY: "KEY": value in the top-level "provenance" object of a JSON file (dumped with
# 2-space indentation), quotes dropped.
field() {
  sed -n '/^  "provenance": {$/,/^  },\{0,1\}$/p' "$1" | grep -o "\"$2\": [^,]*" | head -1 |
    sed -E 's/^"[^"]*": "?//; s/"?$//'
}

if head=$(git -C "$src" rev-parse HEAD 2>/dev/null); then
  [ -z "$(git -C "$src" status --porcelain --untracked-files=no)" ] || head="$head-dirty"
  for f in cv/report.json cv/fold_0/metrics.json cv/fold_1/metrics.json; do
    [ "$(field "$f" commit)" = "$head" ] ||
      fail "$f: commit $(field "$f" commit), the source tree is at $head (rebuild after a commit)"
  done
else
  echo "skip: $src is no git checkout, the commit is not checked"
  [ "$(field cv/report.json commit)" = unknown ] || fail "no git checkout, yet a commit is recorded"
fi
for f in cv/report.json cv/fold_0/metrics.json cv/fold_1/metrics.json; do
  for key in version compiler conv_kernels eigen precision cpu host threads ranks start end \
             wall_seconds config_fingerprint dataset_fingerprint; do
    [ -n "$(field "$f" "$key")" ] || fail "$f: no provenance field $key"
  done
  [ "$(field "$f" host)" = "$(hostname)" ] || fail "$f: host $(field "$f" host), not $(hostname)"
  [ "$(field "$f" threads)" = 2 ] || fail "$f: threads $(field "$f" threads), ran with 2"
  [ "$(field "$f" ranks)" = 1 ] || fail "$f: ranks $(field "$f" ranks)"
  start=$(field "$f" start) end=$(field "$f" end)
  [[ ! "$start" < "$before" && ! "$end" < "$start" && ! "$after" < "$end" ]] ||
    fail "$f: start $start, end $end, not within $before..$after in order"
done
# One config and one dataset: the folds and the report agree on both fingerprints.
for key in config_fingerprint dataset_fingerprint; do
  value=$(field cv/report.json "$key")
  [ "$value" != null ] || fail "report.json: $key is null"
  for f in cv/fold_0/metrics.json cv/fold_1/metrics.json; do
    [ "$(field "$f" "$key")" = "$value" ] || fail "$f: another $key than the report's"
  done
done
# Every checkpoint carries it in its metadata.
for f in cv/fold_0/best.safetensors cv/fold_0/last.safetensors cv/fold_1/best.safetensors cv/fold_0/last.optim.step*.safetensors; do
  grep -aq '"provenance":"{' "$f" || fail "$f: no provenance in the metadata"
  grep -aq "config_fingerprint.....$(field cv/report.json config_fingerprint)" "$f" ||
    fail "$f: another config fingerprint than the report's"
done
# report.md: the block comes last, and the tables before it are those of a report without it.
tail -n 7 cv/report.md | head -n 1 | grep -qx "## Provenance" || { tail -n 9 cv/report.md; fail "report.md does not end with the provenance block"; }
[ "$(grep -c "^## Provenance" cv/report.md)" -eq 1 ] || fail "report.md has the block more than once"
grep -q "^- roadfuse .*, commit $(field cv/report.json commit), " cv/report.md || fail "report.md's block lacks the commit"
grep -q "^- 2 thread(s) x 1 rank(s) on $(hostname)$" cv/report.md || fail "report.md's block lacks threads and host"
echo "ok: report.json, report.md, metrics.json and checkpoints record where the numbers came from"

# The config fingerprint: the same with other threads (the report is written again over the
# finished folds), another with another learning rate.
fingerprint=$(field cv/report.json config_fingerprint)
"$bin" --threads 1 cv "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --set train.threads=1 \
  --out cv > again.log 2>&1 || { cat again.log; fail "cv with other threads failed"; }
[ "$(field cv/report.json threads)" = 1 ] || fail "the rewritten report does not say 1 thread"
[ "$(field cv/report.json config_fingerprint)" = "$fingerprint" ] || fail "train.threads changed the config fingerprint"
"$bin" --threads 2 train "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --set train.epochs=1 \
  --set train.lr=0.002 --fold 0 --out lr > lr.log 2>&1 || { cat lr.log; fail "train with another lr failed"; }
[ "$(field lr/metrics.json config_fingerprint)" != "$fingerprint" ] || fail "train.lr did not change the config fingerprint"
[ "$(field lr/metrics.json dataset_fingerprint)" = "$(field cv/report.json dataset_fingerprint)" ] ||
  fail "the same data gave another dataset fingerprint"
echo "ok: the config fingerprint ignores train.threads and follows train.lr"

# TensorBoard: one event file per fold folder (and per train run), unless the build lacks protobuf.
if grep -q "writes no TensorBoard event files" cv.log; then
  echo "skip: this build has no TensorBoard writer (protoc/libprotobuf missing)"
else
  for d in cv/fold_0 cv/fold_1 lr; do
    n=$(ls "$d"/tb/events.out.tfevents.*."$(hostname)"* 2>/dev/null | wc -l)
    [ "$n" -ge 1 ] || fail "$d/tb holds no event file"
  done
  [ ! -e cv/tb ] || fail "cv wrote a tb/ folder of its own"
  "$bin" --threads 2 train "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --set train.epochs=1 \
    --set train.tensorboard=false --fold 0 --out off > off.log 2>&1 || { cat off.log; fail "train.tensorboard=false failed"; }
  [ ! -e off/tb ] || fail "train.tensorboard=false wrote event files"
  echo "ok: TensorBoard event files in each fold folder, none when switched off"
fi

# Progress lines in a log: plain, with the whole cv's cells and ETA.
grep -q "| cv 0/2 cells done, 2 left, ETA " cv.log || { cat cv.log; fail "no overall ETA on fold 1's lines"; }
grep -q "| cv 1/2 cells done, 1 left, ETA [0-9]" cv.log || { cat cv.log; fail "no measured overall ETA on fold 2's lines"; }
! grep -q $'\r' cv.log || fail "cv's log holds carriage returns"
echo "provenance: ok"
