#!/usr/bin/env bash
# Bad input to the training commands: each fails with a clear message and a non-zero status.
# Usage: train_errors.sh ROADFUSE_BINARY SOURCE_DIR
set -u  # not -e: each check counts its failure and the script goes on
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
failures=0

# expect_failure "what" "pattern" command...: the command must exit non-zero and print pattern.
expect_failure() {
  local what="$1" pattern="$2"
  shift 2
  local out status
  out="$("$@" 2>&1)"
  status=$?
  if [ "$status" -eq 0 ]; then
    echo "FAIL: $what: exited 0"; failures=$((failures + 1)); return
  fi
  if ! grep -qiF -- "$pattern" <<<"$out"; then
    echo "FAIL: $what: output lacks '$pattern':"; echo "$out" | sed 's/^/    /'; failures=$((failures + 1)); return
  fi
  echo "ok: $what (status $status)"
}

config="$src/configs/demo/early_rgb_adi.json"

expect_failure "missing dataset names KITTI and synth" "roadfuse synth" \
  "$bin" train "$config" --set data.root="$work/no_such_dataset" --out "$work/run1"
expect_failure "missing dataset names the folder" "no_such_dataset" \
  "$bin" train "$config" --set data.root="$work/no_such_dataset" --out "$work/run1"
expect_failure "unknown config key" "did you mean train.epochs" \
  "$bin" train "$config" --set train.epoch=3
expect_failure "wrong type" "train.lr" \
  "$bin" train "$config" --set train.lr='"fast"'
expect_failure "missing config file" "nope.json" \
  "$bin" train "$work/nope.json"
expect_failure "cv of an unknown key" "model.topologyy" \
  "$bin" cv "$config" --set model.topologyy=early

# An unwritable output folder: a file where the folder should be.
"$bin" synth --out "$work/ds" --frames 6 --seed 1 --width 160 --height 64 >/dev/null
touch "$work/blocked"
expect_failure "unwritable output folder" "blocked" \
  "$bin" train "$config" --set data.root="$work/ds" --set data.cache_dir="$work/cache" \
  --set data.test_frames=30 --set train.epochs=1 --out "$work/blocked/run"

# A split with no test frames is refused before any training, saying how test_frames scales.
expect_failure "no test frames" "0 test frames of" \
  "$bin" train "$config" --set data.root="$work/ds" --set data.cache_dir="$work/cache" \
  --set data.test_frames=3 --set train.epochs=1 --out "$work/notest"
[ -e "$work/notest/last.safetensors" ] && { echo "FAIL: no test frames: trained anyway"; failures=$((failures + 1)); }

# train.precision "bf16" on a CPU without AVX-512 BF16 (ROADFUSE_DISABLE_BF16 stands for one):
# refused naming the key and why, before the run folder gets anything; an unknown precision too.
expect_failure "bf16 without AVX-512 BF16 names the key" 'train.precision: "bf16"' \
  env ROADFUSE_DISABLE_BF16=1 "$bin" train "$config" --set data.root="$work/ds" \
  --set data.cache_dir="$work/cache" --set data.test_frames=30 --set train.precision=bf16 \
  --set train.epochs=1 --out "$work/nobf16"
expect_failure "bf16 without AVX-512 BF16 says why" "ROADFUSE_DISABLE_BF16" \
  env ROADFUSE_DISABLE_BF16=1 "$bin" train "$config" --set data.root="$work/ds" \
  --set data.cache_dir="$work/cache" --set data.test_frames=30 --set train.precision=bf16 \
  --set train.epochs=1 --out "$work/nobf16"
[ -e "$work/nobf16/last.safetensors" ] && { echo "FAIL: bf16 refused: trained anyway"; failures=$((failures + 1)); }
expect_failure "unknown precision lists the valid ones" '"fp32", "bf16"' \
  "$bin" train "$config" --set train.precision=fp16

# The command line itself.
expect_failure "unknown subcommand is named" "unknown subcommand 'trian'" "$bin" --threads 1 trian "$config"
expect_failure "unknown subcommand lists the subcommands" "the subcommands are synth" "$bin" trian "$config"
expect_failure "no subcommand lists the subcommands" "the subcommands are synth" "$bin"
expect_failure "negative --threads" "expected a thread count (0: the default): a whole number from 0 to 1024" "$bin" --threads -1 summary "$config"
out="$("$bin" --threads -1 summary "$config" 2>&1)"
if [ "${#out}" -gt 300 ]; then echo "FAIL: --threads -1 message is ${#out} characters"; failures=$((failures + 1)); fi
expect_failure "too many --threads" "expected a thread count (0: the default): a whole number from 0 to 1024" "$bin" --threads 5000 summary "$config"
expect_failure "ROADFUSE_THREADS out of range" "1..1024" env ROADFUSE_THREADS=1000000 "$bin" summary "$config"

if [ "$failures" -ne 0 ]; then echo "$failures check(s) failed"; exit 1; fi
echo "all checks passed"
