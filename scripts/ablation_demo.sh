#!/usr/bin/env bash
# The ablation demo on the embedded default dataset (what scripts/run.sh synthesises): fold 0 of
# the demo configs single RGB, single ADI, single ALT, early RGB+ADI and cross RGB+ADI, then
# their test MaxF as one table and which differences are real (roadfuse compare). 6.3 minutes at
# the demo's 30 epochs on an idle 2-core Zen 4, dataset synthesised already; about twice that on a
# 2-core AVX2 machine (docs/SYNTH.md).
#   ROADFUSE_SYNTH_FRAMES (200), ROADFUSE_SYNTH_ARGS (extra `roadfuse synth` arguments, e.g.
#   "--without parking_bays"; the dataset then goes to datasets/synth_ablation unless
#   ROADFUSE_DATASET says where), ROADFUSE_RUN_DIR (runs/ablation_demo), ROADFUSE_BUILD_DIR,
#   ROADFUSE_ABLATION_BEV (1): also the bird's-eye-view models bev_single_lidar (the LiDAR BEV
#   grid alone) and bev_early_rgb_lidar (camera image warped to the grid + the LiDAR grid), trained
#   and scored in BEV (docs/BEV.md); 0 leaves them out.
#   ROADFUSE_ABLATION_MODELS: the demo configs to run instead of the list these variables make
#   (space-separated names of configs/demo/, e.g. "bev_single_lidar bev_early_rgb_lidar").
#   ROADFUSE_ABLATION_SIAMESE=1: also additive cross fusion RGB+ADI with and without Siamese
#   (weight-shared) streams, cross_add_rgb_adi and cross_add_rgb_adi_siamese (two two-stream
#   models more, so off by default to keep the demo's time).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${ROADFUSE_BUILD_DIR:-$root/build}"
frames="${ROADFUSE_SYNTH_FRAMES:-200}"
synth_args="${ROADFUSE_SYNTH_ARGS:-}"
if [ -n "$synth_args" ]; then dataset="${ROADFUSE_DATASET:-datasets/synth_ablation}"; else dataset="${ROADFUSE_DATASET:-datasets/synth}"; fi
out="${ROADFUSE_RUN_DIR:-runs/ablation_demo}"
models=(single_rgb single_adi single_alt early_rgb_adi cross_rgb_adi)
if [ "${ROADFUSE_ABLATION_SIAMESE:-0}" = 1 ]; then models+=(cross_add_rgb_adi cross_add_rgb_adi_siamese); fi
if [ "${ROADFUSE_ABLATION_BEV:-1}" = 1 ]; then models+=(bev_single_lidar bev_early_rgb_lidar); fi
# shellcheck disable=SC2206  # the names are words
if [ -n "${ROADFUSE_ABLATION_MODELS:-}" ]; then models=(${ROADFUSE_ABLATION_MODELS}); fi

"$root/scripts/setup.sh"
"$root/scripts/build.sh" roadfuse
bin="$build/roadfuse"
cd "$root"
# shellcheck source=scripts/synth_dataset.sh
source "$root/scripts/synth_dataset.sh"

ensure_synth_dataset "$bin" "$dataset" "$frames" "$synth_args"

mkdir -p "$out"
for m in "${models[@]}"; do
  rm -rf "${out:?}/$m"
  "$bin" train "configs/demo/$m.json" --fold 0 --set "data.root=$dataset" --out "$out/$m" | tee "$out/$m.txt"
done

echo
echo "## fold 0 on $dataset ($frames frames${synth_args:+, $synth_args}), test set"
echo "| model | view | test MaxF | test PRE | test REC | test BEV MaxF |"
echo "|---|---|---:|---:|---:|---:|"
for m in "${models[@]}"; do
  line="$(grep -E '^[^ ]+: best val MaxF' "$out/$m.txt" | tail -1)"
  maxf="$(sed -E 's/.*test MaxF ([0-9.]+) %.*/\1/' <<<"$line")"
  pre="$(sed -E 's/.*PRE ([0-9.]+) %.*/\1/' <<<"$line")"
  rec="$(sed -E 's/.*REC ([0-9.]+) %.*/\1/' <<<"$line")"
  bev_line="$(grep -E '^[^ ]+: test BEV MaxF' "$out/$m.txt" | tail -1 || true)"
  bev_maxf="$( [ -n "$bev_line" ] && sed -E 's/.*test BEV MaxF ([0-9.]+) %.*/\1/' <<<"$bev_line" || echo n/a)"
  # A BEV model's perspective scores are its output warped back to the image.
  view=perspective
  case "$m" in bev_*) view="BEV (perspective warped back)" ;; esac
  echo "| $m | $view | $maxf | $pre | $rec | $bev_maxf |"
done
# Which differences are larger than noise: one fold each, so the paired bootstrap over the test
# frames (docs/STATISTICS.md) is what can tell.
runs=()
for m in "${models[@]}"; do runs+=("$out/$m"); done
"$bin" compare "${runs[@]}" --out "$out/compare" >/dev/null
echo
awk '/^## Which differences are real/ {on=1} on && /^## / && !/Which differences/ {exit} on' "$out/compare/compare.md"
