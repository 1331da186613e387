#!/usr/bin/env bash
# Numeric check of `roadfuse export --onnx` against a real ONNX runtime: each checkpoint is
# exported with --sample (a fixed input and roadfuse's own logits and probabilities for it), the
# model runs in ONNX Runtime (npm's onnxruntime-node, its bundled linux x64 CPU library) and its
# outputs must equal roadfuse's within TOLERANCE x (1 + |value|) element by element (default 1e-5;
# scripts/check_onnx.js says why).
#
# Usage: scripts/check_onnx.sh [CHECKPOINT...]
#   Without checkpoints it makes its own: a small synthetic set and a 3-epoch training of every
#   topology (single, early, late, cross, cross_add, a 3-input cross, attention with both gates
#   and with the spatial gate only, cross_add with Siamese streams; with and without batch norm,
#   at an input size that needs padding, each padding mode), under a minute on 2 cores.
# Environment: ROADFUSE_BINARY (default build/roadfuse), TOLERANCE, ORT_DIR (where onnxruntime-node
# is installed, default ~/.cache/roadfuse/onnxruntime-node), ORT_VERSION (default 1.31.1).
# Needs node and npm (Debian: nodejs npm) and the npm registry once; building and ctest never do.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${ROADFUSE_BINARY:-$root/build/roadfuse}"
tolerance="${TOLERANCE:-1e-5}"
# shellcheck source=scripts/onnxruntime_node.sh
source "$root/scripts/onnxruntime_node.sh"

[ -x "$bin" ] || { echo "check_onnx.sh: no roadfuse binary at $bin (scripts/build.sh roadfuse, or set ROADFUSE_BINARY)" >&2; exit 1; }
ort_node_setup check_onnx.sh || exit 1
echo "runtime: $ort_runtime (CPU)"

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
checkpoints=("$@")
own=0
if [ ${#checkpoints[@]} -eq 0 ]; then
  own=1
  "$bin" synth --out "$work/ds" --frames 10 --seed 5 --width 160 --height 64 >/dev/null
  # 29x75 pads to 32x80 at depth 3.
  common=(--set data.root="$work/ds" --set data.cache_dir="$work/cache" --set data.height=29
          --set data.width=75 --set data.test_frames=30 --set data.augment.copies=1 --set model.base=4
          --set model.depth=3 --set train.epochs=3 --set train.batch=2 --set train.lr=3e-3
          --set eval.pictures=0 --set eval.bev=false)
  # name topology inputs batch_norm padding [KEY=VALUE]: every topology, every padding mode.
  models=("single single [\"rgb\"] true replicate"
          "early early [\"rgb\",\"adi\"] true zeros"
          "early_nobn early [\"rgb\",\"adi\"] false reflect"
          "late late [\"rgb\",\"adi\"] true replicate"
          "cross cross [\"rgb\",\"adi\"] true replicate"
          "cross_add cross_add [\"rgb\",\"adi\"] false replicate"
          "cross3 cross [\"rgb\",\"adi\",\"alt\"] true replicate model.skip_routing=[2,0,1]"
          "attention attention [\"rgb\",\"adi\"] true replicate"
          "attention_nobn attention [\"rgb\",\"adi\"] false zeros"
          "attention_spatial attention [\"rgb\",\"adi\",\"alt\"] true reflect model.attention.channel=false"
          "cross_add_siamese cross_add [\"rgb\",\"adi\"] true replicate model.share_weights=true")
  for m in "${models[@]}"; do
    read -r name topology inputs bn padding extra <<<"$m"
    sets=()
    [ -n "${extra:-}" ] && sets=(--set "$extra")
    "$bin" --threads 2 train "$root/configs/base.json" "${common[@]}" --set model.topology="$topology" \
      --set data.inputs="$inputs" --set model.batch_norm="$bn" --set model.padding="$padding" \
      "${sets[@]}" --out "$work/runs/$name" > "$work/$name.log" 2>&1 ||
      { cat "$work/$name.log"; echo "check_onnx.sh: training $name failed" >&2; exit 1; }
    checkpoints+=("$work/runs/$name/last.safetensors")
  done
fi

failures=0
for ckpt in "${checkpoints[@]}"; do
  name="$(basename "$(dirname "$ckpt")")_$(basename "$ckpt" .safetensors)"
  "$bin" export "$ckpt" --onnx "$work/$name.onnx" --sample "$work/$name.sample" > "$work/$name.export.log" 2>&1 ||
    { cat "$work/$name.export.log"; echo "FAIL: $ckpt: export failed"; failures=$((failures + 1)); continue; }
  echo "== $ckpt: $(grep -o '([^)]*fusion[^)]*)' "$work/$name.export.log" | head -1)"
  node "$root/scripts/check_onnx.js" "$work/$name.onnx" "$work/$name.sample" "$tolerance" ||
    failures=$((failures + 1))
done
# The check itself: a model against another model's sample (the same inputs) must fail.
if [ "$own" -eq 1 ]; then
  if node "$root/scripts/check_onnx.js" "$work/late_last.onnx" "$work/cross_last.sample" "$tolerance" >/dev/null 2>&1; then
    echo "FAIL: the late model passed against the cross model's sample"; failures=$((failures + 1))
  else
    echo "ok: the late model fails against the cross model's sample (the comparison is not vacuous)"
  fi
fi
if [ "$failures" -ne 0 ]; then echo "$failures model(s) differ from roadfuse"; exit 1; fi
echo "all ${#checkpoints[@]} exported models match roadfuse within $tolerance x (1 + |value|)"
