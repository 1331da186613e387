#!/usr/bin/env bash
# Every numeric option of every subcommand says in words what it expects when given a value out
# of range or not a number ("expected a fold number: a whole number from 0 up, got \"two\""), not
# CLI11's "Value 0 not in range 0.000000 to 1.8e308"; good values still pass.
# Usage: option_checks.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"

cfg="$src/configs/demo/early_rgb_adi.json"
# refused EXPECTED VALUE ARGS...: roadfuse ARGS exits non-zero saying "expected EXPECTED..., got "VALUE"".
refused() {
  local expected="$1" value="$2"
  shift 2
  if "$bin" "$@" > out.log 2>&1; then cat out.log; fail "accepted: $*"; fi
  grep -qF "expected $expected" out.log && grep -qF "got \"$value\"" out.log \
    || { cat out.log; fail "expected 'expected $expected ... got \"$value\"' from: $*"; }
  ! grep -q "not in range" out.log || { cat out.log; fail "CLI11's range message from: $*"; }
}
refused "a fold number: a whole number from 0 up" -1 train "$cfg" --fold -1
refused "a fold number: a whole number from 0 up" two train "$cfg" --fold two
refused "a fold number: a whole number from 0 up" 1.5 eval m.safetensors --fold 1.5
refused "an input height in pixels: a whole number from 1 to 1048576" 0 summary "$cfg" --height 0
refused "an input width in pixels: a whole number from 1" two summary "$cfg" --width two
refused "an input height in pixels: a whole number from 1" 0 export m.safetensors --onnx m.onnx --height 0
refused "a seed: a whole number from 0 up" two robustness m.safetensors --seed two
refused "a frame count: a whole number from 1 to 1000000" 0 synth --out s --frames 0
refused "a seed: a whole number from 0 up" x synth --out s --seed x
refused "an image width in pixels: a whole number from 16 to 10000" 5 synth --out s --width 5
refused "an image height in pixels: a whole number from 16 to 10000" 1e9 synth --out s --height 1e9
refused "an azimuth field in degrees: a number from 1 to 360" 400 synth --out s --lidar-fov 400
refused "an azimuth field in degrees: a number from 1 to 360" nan synth --out s --lidar-fov nan
refused "an ADI window radius: a whole number from 1 to 50" 0 lidar-images --kitti k --frame f --out o --adi-radius 0
refused "a percentile: a number from 0 to 100" 101 lidar-images --kitti k --frame f --out o --alt-clip-percentile 101
refused "a box filter size (odd): a whole number from 1 to 255" two ensemble a.safetensors b.safetensors --kernel-size two
refused "the confidence margin alpha: a number from 0 to 1" two ensemble a.safetensors b.safetensors --alpha two
refused "a box filter size (odd): a whole number from 1 to 255" 0 predict a.safetensors --kitti k --out o --kernel-size 0
refused "a thread count (0: the default): a whole number from 0 to 1024" many --threads many summary "$cfg"
# Good values pass the checks.
"$bin" summary "$cfg" --height 64 --width 208 > ok.log 2>&1 || { cat ok.log; fail "summary with good sizes"; }
"$bin" synth --out s --frames 1 --width 64 --height 32 --lidar-fov 90.5 --seed 3 > ok.log 2>&1 || { cat ok.log; fail "synth with good values"; }
echo "all checks passed"
