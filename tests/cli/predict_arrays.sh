#!/usr/bin/env bash
# roadfuse predict --save-arrays on the real KITTI frame in tests/data: the network input and the
# probability at the model's size land as .npy with the right shapes, beside the PNG; two
# checkpoints are refused (one model's arrays); a model with data.lidar.resolution "network" gets
# its own ADI, and one with data.lidar.adi_scale "linear" its linear ADI. The models are
# untrained `roadfuse init` ones.
# Usage: predict_arrays.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"

"$bin" init "$src/configs/demo/cross_rgb_adi.json" --set model.base=2 --set model.depth=2 \
  --set data.height=40 --set data.width=130 --out m.safetensors > /dev/null 2>&1 || fail "init"
"$bin" --threads 1 predict m.safetensors --kitti "$src/tests/data/kitti" --split training --out p \
  --save-arrays > p.log 2>&1 || { cat p.log; fail "predict --save-arrays"; }
[ -f p/um_road_000000.png ] || fail "no probability PNG"
for f in um_000000_input um_000000_probability; do
  [ -f "p/arrays/$f.npy" ] || fail "no p/arrays/$f.npy"
done
head -c 128 p/arrays/um_000000_input.npy | grep -q "'shape': (1, 4, 40, 130)" || fail "input shape: $(head -c 128 p/arrays/um_000000_input.npy)"
head -c 128 p/arrays/um_000000_probability.npy | grep -q "'shape': (40, 130)" || fail "probability shape: $(head -c 128 p/arrays/um_000000_probability.npy)"
head -c 128 p/arrays/um_000000_probability.npy | grep -q "'descr': '<f4'" || fail "probability dtype"
# A probability file holds 40 x 130 float32 after its header.
size=$(stat -c %s p/arrays/um_000000_probability.npy)
[ "$size" -gt $((40 * 130 * 4)) ] && [ "$size" -lt $((40 * 130 * 4 + 256)) ] || fail "probability size $size"

# A model made with data.lidar.resolution "network" gets its ADI made on its 130x40 grid, from its
# checkpoint's config: the same RGB planes as the image-resolution model's input, another ADI.
"$bin" init "$src/configs/demo/cross_rgb_adi.json" --set model.base=2 --set model.depth=2 \
  --set data.height=40 --set data.width=130 --set data.lidar.resolution=network --out g.safetensors > /dev/null 2>&1 || fail "init (network)"
"$bin" --threads 1 predict g.safetensors --kitti "$src/tests/data/kitti" --split training --out g \
  --save-arrays > g.log 2>&1 || { cat g.log; fail "predict --save-arrays (network)"; }
a=p/arrays/um_000000_input.npy b=g/arrays/um_000000_input.npy
header=$(( $(od -An -tu2 -j8 -N2 "$a") + 10 ))
[ "$(stat -c %s "$a")" -eq "$(stat -c %s "$b")" ] || fail "input sizes differ"
rgb=$((3 * 40 * 130 * 4))
cmp -s <(tail -c +$((header + 1)) "$a" | head -c $rgb) <(tail -c +$((header + 1)) "$b" | head -c $rgb) ||
  fail "the RGB planes differ between resolutions"
! cmp -s <(tail -c +$((header + rgb + 1)) "$a") <(tail -c +$((header + rgb + 1)) "$b") ||
  fail "the ADI plane is the same at both resolutions"

# The demo configs scale the ADI by log (data.lidar.adi_scale); a model made with "linear" gets
# the linear ADI from its checkpoint's config: the same RGB planes, and each of its ADI values v
# below saturation is ln(1 + 100 v) / ln(101) in the "log" model's input.
grep -q '"adi_scale": "log"' "$src/configs/demo/base.json" || fail "the demo configs no longer use the log ADI"
"$bin" init "$src/configs/demo/cross_rgb_adi.json" --set model.base=2 --set model.depth=2 \
  --set data.height=40 --set data.width=130 --set data.lidar.adi_scale=linear --out l.safetensors > /dev/null 2>&1 || fail "init (linear)"
"$bin" --threads 1 predict l.safetensors --kitti "$src/tests/data/kitti" --split training --out l \
  --save-arrays > l.log 2>&1 || { cat l.log; fail "predict --save-arrays (linear)"; }
c=l/arrays/um_000000_input.npy
cmp -s <(tail -c +$((header + 1)) "$a" | head -c $rgb) <(tail -c +$((header + 1)) "$c" | head -c $rgb) ||
  fail "the RGB planes differ between ADI scales"
planes() { tail -c +$((header + rgb + 1)) "$1" | od -An -v -tf4 | tr -s ' ' '\n' | grep -v '^$'; }
paste <(planes "$c") <(planes "$a") | awk '
  { n++; if ($1 < 1) { d = $2 - log(1 + 100 * $1) / log(101); if (d < 0) d = -d; if (d > worst) worst = d;
                        if ($1 > 0.001 && $1 < 0.05) low++ } }
  END { printf "compared %d values, %d at road level, largest difference %g\n", n, low, worst;
        exit !(n == 40 * 130 && low > 500 && worst < 2e-5) }' > scale.log || { cat scale.log; fail "the log ADI is not ln(1 + 100 linear) / ln(101)"; }

cp m.safetensors m2.safetensors  # two models (the same file twice is refused as such)
set +e
"$bin" --threads 1 predict m.safetensors m2.safetensors --kitti "$src/tests/data/kitti" --split training \
  --out q --save-arrays > q.log 2>&1
status=$?
set -e
[ $status -ne 0 ] || fail "--save-arrays with two checkpoints was accepted"
grep -q -- "--save-arrays" q.log || { cat q.log; fail "the error does not name --save-arrays"; }
[ ! -d q/arrays ] || fail "wrote arrays for a refused run"
echo "predict_arrays: ok"
