#!/usr/bin/env bash
# Run folders: a refused run leaves the folder byte-identical (a finished ablation's table and a
# cv's config.resolved.json are not rewritten by a run of another config), and two runs on one
# --out cannot write at once: while train, cv or ablate runs, a second one on its folder fails at
# once naming the holder's pid and host (<out>/.lock). A hand-edited metrics.json of a finished
# fold is refused, naming the file. An interrupted cv says to run the same command again (it
# takes no --resume).
# Usage: run_folders.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/tiny_model.sh"

tiny_dataset 12 3
cfg="$src/configs/demo/early_rgb_adi.json"
quick=("${tiny[@]}" --set data.folds=2 --set data.augment.copies=1 --set train.epochs=1 --set eval.pictures=0)
cat > grid.json <<GRID
{"base": "$src/configs/demo/base.json",
 "runs": [{"name": "single_rgb", "set": {"model": {"topology": "single"}, "data": {"inputs": ["rgb"]}}},
          {"name": "early_rgb_adi", "set": {"model": {"topology": "early"}, "data": {"inputs": ["rgb", "adi"]}}}]}
GRID
# Every file's bytes under a folder, the lock file included.
sums() { (cd "$1" && find . -type f -print0 | sort -z | xargs -0 md5sum); }

# A refused ablation leaves the finished table and every run folder as they were.
"$bin" --threads 1 ablate grid.json "${quick[@]}" --out abl > abl.log 2>&1 || { cat abl.log; fail "ablate"; }
[ -s abl/ablation.md ] || fail "no ablation table"
sums abl > abl.before
if "$bin" --threads 1 ablate grid.json "${quick[@]}" --set train.lr=0.01 --out abl > abl2.log 2>&1; then
  cat abl2.log; fail "ablate with another train.lr was not refused"
fi
grep -q "another train config (train.lr" abl2.log || { cat abl2.log; fail "the refusal does not name train.lr"; }
sums abl > abl.after
cmp -s abl.before abl.after || { diff abl.before abl.after; fail "the refused ablate changed the folder"; }
! grep -q "failed:" abl/ablation.md || fail "the finished table got failed rows"

# A refused cv leaves its config.resolved.json (and everything else) as it was.
"$bin" --threads 1 cv "$cfg" "${quick[@]}" --out cv > cv.log 2>&1 || { cat cv.log; fail "cv"; }
sums cv > cv.before
if "$bin" --threads 1 cv "$cfg" "${quick[@]}" --set train.lr=0.01 --out cv > cv2.log 2>&1; then
  cat cv2.log; fail "cv with another train.lr was not refused"
fi
grep -q "train.lr" cv2.log || { cat cv2.log; fail "the cv refusal does not name train.lr"; }
sums cv > cv.after
cmp -s cv.before cv.after || { diff cv.before cv.after; fail "the refused cv changed the folder"; }
echo "ok: refused runs leave their folders byte-identical"

# A hand-edited metrics.json of a finished fold does not go into the report: it is checked
# against the fold's checkpoints and refused, naming the file; the folder stays as it was.
# edited SED PATTERN: cv/fold_0/metrics.json edited by SED is refused with PATTERN.
cp cv/fold_0/metrics.json metrics.keep
edited() {
  sed -E -i "$1" cv/fold_0/metrics.json
  sums cv > cv.before
  if "$bin" --threads 1 cv "$cfg" "${quick[@]}" --out cv > cv3.log 2>&1; then
    cat cv3.log; fail "cv took a metrics.json edited by '$1'"
  fi
  grep -q "cv/fold_0/metrics.json: $2" cv3.log || { cat cv3.log; fail "edited by '$1': expected '$2'"; }
  sums cv > cv.after
  cmp -s cv.before cv.after || { diff cv.before cv.after; fail "the refused cv changed the folder"; }
  cp metrics.keep cv/fold_0/metrics.json
}
edited 's/"best_epoch": [0-9]+/"best_epoch": 7/' "best_epoch is 7, cv/fold_0/best.safetensors says 0"
edited 's/"best_val_maxf": [-0-9.e]+/"best_val_maxf": 0.99/' "best_val_maxf is 0.99"
edited 's/"fold": 0/"fold": 1/' "records fold 1, but this is the folder of fold 0"
edited 's/^  "test_frames": [0-9]+/  "test_frames": 99/' "test.perspective.all.frames [0-9]* is not test_frames 99"
"$bin" --threads 1 cv "$cfg" "${quick[@]}" --out cv > cv4.log 2>&1 || { cat cv4.log; fail "cv with its own metrics.json"; }
echo "ok: an edited metrics.json is refused"

# One run per folder. hold NAME COMMAND...: starts the command in the background, waits until it
# holds NAME/.lock, then a second command on NAME must fail at once naming the first one's pid.
holder=0
hold() {
  local dir="$1"
  shift
  "$@" --out "$dir" > "$dir.first.log" 2>&1 &
  holder=$!
  for _ in $(seq 600); do
    [ -s "$dir/.lock" ] && break
    kill -0 "$holder" 2>/dev/null || { cat "$dir.first.log"; fail "the first run on $dir ended early"; }
    sleep 0.1
  done
  [ -s "$dir/.lock" ] || fail "$dir/.lock was never written"
  grep -q "^pid $holder on $(hostname)" "$dir/.lock" || { cat "$dir/.lock"; fail "$dir/.lock does not name pid $holder"; }
  if timeout 60 "$@" --out "$dir" > "$dir.second.log" 2>&1; then
    cat "$dir.second.log"; fail "a second run on $dir was not refused"
  fi
  grep -q "another roadfuse run is writing this folder (pid $holder on $(hostname)" "$dir.second.log" \
    || { cat "$dir.second.log"; fail "the second run on $dir does not name the holder"; }
}
long=("${tiny[@]}" --set data.folds=2 --set train.epochs=200 --set eval.pictures=0)
hold tr "$bin" --threads 1 train "$cfg" "${long[@]}"
kill -INT "$holder"; wait "$holder" || true
hold cvl "$bin" --threads 1 cv "$cfg" "${long[@]}"
for _ in $(seq 600); do [ -s cvl/fold_0/metrics.jsonl ] && break; sleep 0.1; done  # training, not building the cache
kill -INT "$holder"; wait "$holder" || true
# The interrupted cv says how to continue it, in flags cv takes.
grep -q "run the same command again to continue" cvl.first.log || { cat cvl.first.log; fail "cv's interrupt message"; }
! grep -q -- "--resume" cvl.first.log || { cat cvl.first.log; fail "cv's interrupt message names --resume, which cv rejects"; }
[ ! -s cvl/.lock ] || fail "the interrupted cv left its pid in cvl/.lock"
hold abl_lock "$bin" --threads 1 ablate grid.json "${long[@]}"
kill -INT "$holder"; wait "$holder" || true
echo "ok: a second run on a locked folder is refused, naming the holder"
echo "all checks passed"
