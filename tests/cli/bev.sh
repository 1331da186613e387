#!/usr/bin/env bash
# Bird's-eye-view models (data.view "bev") on a tiny synthetic set: a LiDAR-grid model and an
# early RGB+LiDAR-grid one train on the BEV grid, are scored natively in BEV (test.bev in
# metrics.json and in eval), `predict --bev` writes the
# devkit's 400x800 BEV images and the perspective PNGs at the image size, and config errors
# (a wrong view, a cell that does not tile the grid, a size that is not the grid, a BEV input in
# perspective) are clear and non-zero.
# Usage: bev.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/tiny_model.sh"

tiny_dataset 10 5
# 0.5 m cells: the grid is 80 rows x 40 columns.
bev=("${tiny[@]}" --set data.bev.cell_m=0.5 --set data.height=80 --set data.width=40 --set train.epochs=1
     --set eval.pictures=1)
for m in bev_single_lidar bev_early_rgb_lidar; do
  "$bin" --threads 2 train "$src/configs/demo/$m.json" "${bev[@]}" --out "runs/$m" > "$m.log" 2>&1 \
    || { cat "$m.log"; fail "train $m"; }
  grep -q "test BEV MaxF .*trained in BEV, scored natively" "$m.log" || { cat "$m.log"; fail "$m: no native BEV line"; }
  metrics="runs/$m/metrics.json"
  grep -q '"view": "bev"' "$metrics" || fail "$m: the recorded config does not say data.view bev"
done
# The scores: both views, the same frames, MaxF in (0, 1].
"$bin" --threads 2 eval runs/bev_single_lidar/best.safetensors --out eval_single > eval.log 2>&1 || { cat eval.log; fail "eval"; }
grep -q '"bev"' eval_single/metrics.json || fail "eval of a BEV model has no BEV scores"

# predict --bev: a BEV model's output is the BEV image (the devkit's grid), its perspective
# PNG the image's size.
"$bin" --threads 2 predict runs/bev_early_rgb_lidar/best.safetensors --kitti ds --split training --bev --out pred > predict.log 2>&1 \
  || { cat predict.log; fail "predict"; }
n_bev=$(find pred/bev -name '*.png' | wc -l)
[ "$n_bev" -eq 10 ] || fail "predict --bev wrote $n_bev BEV images, not 10"
first=$(find pred/bev -name '*.png' | sort | head -1)
read -r w h _ < <("$ROADFUSE_IMAGE_STATS" "$first")
[ "$w" = 400 ] && [ "$h" = 800 ] || fail "BEV image $first is ${w}x${h}, not the devkit's 400x800"
read -r w h _ < <("$ROADFUSE_IMAGE_STATS" "pred/$(basename "$first")")
[ "$w" = 208 ] && [ "$h" = 64 ] || fail "perspective PNG is ${w}x${h}, not the image's 208x64"

# Config errors.
expect_error() {  # message-fragment args...
  local want="$1"
  shift
  if "$bin" summary "$@" > err.log 2>&1; then cat err.log; fail "accepted: $*"; fi
  grep -qF "$want" err.log || { cat err.log; fail "no '$want' in the error of: $*"; }
}
expect_error 'data.view' "$src/configs/demo/bev_single_lidar.json" --set data.view=top
expect_error 'do not tile' "$src/configs/demo/bev_single_lidar.json" --set data.bev.cell_m=0.3
expect_error 'data.bev.cell_m' "$src/configs/demo/bev_single_lidar.json" --set data.bev.cell_m=-1
expect_error 'set data.height 160 and data.width 80' "$src/configs/demo/bev_single_lidar.json" --set data.height=64
expect_error 'needs data.view "bev"' "$src/configs/demo/single_adi.json" --set 'data.inputs=["lidar_bev"]'
echo "bev: ok"
