#!/usr/bin/env bash
# `roadfuse export` on a trained checkpoint: the ONNX file and the sample are written (atomically:
# no temp file is left, a rewrite replaces the file), --height/--width and --no-logits apply, and
# bad arguments fail naming what is wrong. In a build without ONNX it must say so and fail.
# (tests/test_train_export.cpp checks the graphs; scripts/check_onnx.sh the numbers.)
# Usage: export.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"

"$bin" synth --out ds --frames 6 --seed 2 --width 160 --height 64 >/dev/null
"$bin" --threads 2 train "$src/configs/demo/early_rgb_adi.json" --set data.root="$work/ds" \
  --set data.cache_dir="$work/cache" --set data.height=29 --set data.width=75 --set data.test_frames=30 \
  --set data.augment.copies=1 --set model.base=2 --set model.depth=2 --set model.batch_norm=true \
  --set train.epochs=1 --set eval.pictures=0 --set eval.bev=false --out run > train.log 2>&1 ||
  { cat train.log; fail "training the checkpoint failed"; }
ckpt=run/last.safetensors

if ! "$bin" export "$ckpt" --onnx out/model.onnx > export.log 2>&1; then
  grep -q "without ONNX support" export.log || { cat export.log; fail "export failed without saying why"; }
  [ ! -e out/model.onnx ] || fail "a build without ONNX wrote a file"
  echo "ok: this build has no ONNX support and says so"
  exit 0
fi
cat export.log
[ -s out/model.onnx ] && [ -d out ] || fail "no model.onnx"
grep -qF "inputs input [batch, 4, 29, 75]; outputs probability, logits" export.log || fail "export names no inputs/outputs"
[ -z "$(ls out | grep -F .tmp.)" ] || fail "a temp file was left: $(ls out)"
echo "ok: export writes the model, naming its inputs and outputs"

before=$(sha256sum out/model.onnx | cut -d' ' -f1)
"$bin" export "$ckpt" --onnx out/model.onnx --height 32 --width 80 --no-logits --sample out/sample > export2.log 2>&1 ||
  { cat export2.log; fail "the second export failed"; }
grep -qF "inputs input [batch, 4, 32, 80]; outputs probability" export2.log || { cat export2.log; fail "--height/--width/--no-logits ignored"; }
[ "$before" != "$(sha256sum out/model.onnx | cut -d' ' -f1)" ] || fail "the second export did not replace the file"
for f in input.npy logits.npy probability.npy sample.json; do [ -s "out/sample/$f" ] || fail "sample lacks $f"; done
[ "$(ls out)" = "$(printf 'model.onnx\nsample')" ] || fail "unexpected files: $(ls out)"
echo "ok: a rewrite replaces the file; --sample writes the input and roadfuse's outputs"

expect_failure() {
  local what="$1" pattern="$2"
  shift 2
  local out status
  set +e
  out="$("$@" 2>&1)"
  status=$?
  set -e
  [ "$status" -ne 0 ] || fail "$what: exited 0"
  grep -qiF -- "$pattern" <<<"$out" || { echo "$out"; fail "$what: output lacks '$pattern'"; }
  echo "ok: $what (status $status)"
}
expect_failure "no --onnx" "--onnx is required" "$bin" export "$ckpt"
touch blocked
expect_failure "unwritable output" "blocked/model.onnx" "$bin" export "$ckpt" --onnx blocked/model.onnx
expect_failure "missing checkpoint" "nope.safetensors" "$bin" export nope.safetensors --onnx x.onnx
expect_failure "unknown override" "model.topologyy" "$bin" export "$ckpt" --onnx x.onnx --set model.topologyy=late
[ ! -e x.onnx ] || fail "a failed export wrote x.onnx"
echo "all checks passed"
