#!/usr/bin/env bash
# No command writes into the dataset it reads or over a file it did not make
# (train/core/outputs.h): predict, lidar-images, train and score refuse an output inside
# <root>/training or <root>/testing (also through a symbolic link), leaving the ground truth
# untouched; init refuses to replace a trained checkpoint and score a PNG, unless --force;
# predict, ensemble, synth and compare refuse a non-empty folder they did not write, unless --force, and
# write again into their own.
# Usage: outputs.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/tiny_model.sh"

# refused LOG PATTERN COMMAND...: the command exits 1 and says PATTERN.
refused() {
  local log="$1" pattern="$2"
  shift 2
  if "$@" > "$log" 2>&1; then cat "$log"; fail "not refused: $*"; fi
  grep -q -- "$pattern" "$log" || { cat "$log"; fail "expected '$pattern' from: $*"; }
}

tiny_dataset 12 1
sums() { find ds -type f ! -name .roadfuse-output -print0 | sort -z | xargs -0 md5sum; }
sums > before.md5
cfg="$src/configs/demo/early_rgb_adi.json"
"$bin" --threads 1 train "$cfg" "${tiny[@]}" --set train.epochs=1 --set eval.pictures=0 --out run \
  > train.log 2>&1 || { cat train.log; fail "train"; }
[ -s run/best.safetensors ] || fail "no best.safetensors"

# Into the dataset: never, not even with --force.
refused p1.log "is inside the dataset" "$bin" --threads 1 predict run/best.safetensors --kitti ds --split training \
  --out ds/training/gt_image_2
refused p2.log "is inside the dataset" "$bin" --threads 1 predict run/best.safetensors --kitti ds --split training \
  --out ds/training/gt_image_2 --force
ln -s ds/training alias
refused p3.log "is inside the dataset" "$bin" --threads 1 predict run/best.safetensors --kitti ds --split training \
  --out alias/gt_image_2
refused p4.log "is inside the dataset" "$bin" --threads 1 predict run/best.safetensors --kitti ds --split training \
  --out ds/training
refused l1.log "is inside the dataset" "$bin" lidar-images --kitti ds --frame um_000000 --out ds/training/velodyne
refused t1.log "is inside the dataset" "$bin" --threads 1 train "$cfg" "${tiny[@]}" --set train.epochs=1 \
  --out ds/training/run
refused s1.log "is inside the dataset" "$bin" score --pred ds/training/gt_image_2 --kitti ds \
  --out ds/training/gt_image_2/um_road_000000.png --force
refused c1.log "is inside the dataset" "$bin" --threads 1 prepare "$cfg" "${tiny[@]}" --set data.cache_dir=ds/testing/cache
sums > after.md5
cmp -s before.md5 after.md5 || { diff before.md5 after.md5; fail "the dataset changed"; }
[ ! -e ds/training/run ] && [ ! -e ds/testing ] || fail "a refused command created a folder in the dataset"

# init over a trained checkpoint: refused; over its own untrained one: fine; --force replaces.
cp run/best.safetensors trained.safetensors
refused i1.log "is not an untrained checkpoint" "$bin" init "$cfg" "${tiny[@]}" --out trained.safetensors
cmp -s run/best.safetensors trained.safetensors || fail "init replaced the trained checkpoint"
"$bin" init "$cfg" "${tiny[@]}" --out init.safetensors > /dev/null || fail "init"
"$bin" init "$cfg" "${tiny[@]}" --set train.seed=2 --out init.safetensors > /dev/null || fail "init over its own output"
"$bin" init "$cfg" "${tiny[@]}" --out trained.safetensors --force > /dev/null || fail "init --force"
! cmp -s run/best.safetensors trained.safetensors || fail "init --force did not replace the file"

# score --out over a PNG: refused; over its own JSON: fine.
cp ds/training/gt_image_2/um_road_000000.png gt.png
"$bin" --threads 1 predict run/best.safetensors --kitti ds --split training --out pred > pred.log 2>&1 \
  || { cat pred.log; fail "predict"; }
refused s2.log "is not a score JSON" "$bin" score --pred pred --kitti ds --out gt.png
cmp -s gt.png ds/training/gt_image_2/um_road_000000.png || fail "score replaced the PNG"
"$bin" score --pred pred --kitti ds --out s.json > /dev/null || fail "score"
"$bin" score --pred pred --kitti ds --out s.json > /dev/null || fail "score over its own JSON"

# Folders: their own is written again, a foreign one only with --force.
"$bin" --threads 1 predict run/best.safetensors --kitti ds --split training --out pred > pred.log 2>&1 \
  || { cat pred.log; fail "predict into its own folder"; }
mkdir notes && echo "mine" > notes/um_road_000000.png && cp notes/um_road_000000.png mine.png
refused p5.log "did not write (um_road_000000.png)" "$bin" --threads 1 predict run/best.safetensors --kitti ds \
  --split training --out notes
cmp -s mine.png notes/um_road_000000.png || fail "predict replaced a file it did not write"
refused e1.log "did not write" "$bin" --threads 1 ensemble run/best.safetensors init.safetensors --out notes --weights 1,1 --method weighted
refused y1.log "did not write" "$bin" synth --out notes --frames 2 --width 64 --height 32
refused m1.log "did not write" "$bin" compare run run --out run
[ ! -e run/compare.md ] || fail "compare wrote into a run folder"
"$bin" --threads 1 predict run/best.safetensors --kitti ds --split training --out notes --force > pred.log 2>&1 \
  || { cat pred.log; fail "predict --force"; }
! cmp -s mine.png notes/um_road_000000.png || fail "predict --force wrote nothing"
"$bin" synth --out ds --frames 12 --seed 1 --width 208 --height 64 > /dev/null || fail "synth into its own folder"
echo "all checks passed"
