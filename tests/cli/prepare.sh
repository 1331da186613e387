#!/usr/bin/env bash
# roadfuse prepare on a tiny synthetic dataset: builds the cache once, reuses it, rebuilds on a
# changed data key. Usage: prepare.sh ROADFUSE_BIN SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"

# The generator's version (scripts/run.sh regenerates a dataset of another one): a bare integer,
# printed without --out.
"$bin" synth --generator >generator.txt
grep -Eqx '[1-9][0-9]*' generator.txt

"$bin" --threads 2 synth --out data --frames 12 --seed 3 --width 320 --height 96 >/dev/null
common=(--set data.root=data --set data.cache_dir=cache --set data.height=32 --set data.width=104
        --set 'data.inputs=["rgb","adi"]' --set model.topology=early --set data.augment.copies=3)

"$bin" --threads 2 prepare "$src/configs/base.json" "${common[@]}" >first.txt
cat first.txt
grep -q "prepare: built cache" first.txt
# 12 frames: round(89 * 12 / 289) = 4 test frames kept once, 8 train/val frames x 3 copies.
grep -q "prepare: 28 samples (12 source frames) of 4 x 32 x 104; test 4" first.txt
dir=$(sed -n 's/^prepare: built cache \(.*\) in .*/\1/p' first.txt)
test -f "$dir/index.json"
test -f "$dir/splits.json"
test "$(stat -c %s "$dir/samples.bin")" -gt $((28 * (4 * 32 * 104 * 4)))

"$bin" --threads 1 prepare "$src/configs/base.json" "${common[@]}" >second.txt
grep -q "prepare: reused cache $dir " second.txt

"$bin" prepare "$src/configs/base.json" "${common[@]}" --set data.seed=1 >third.txt
grep -q "prepare: built cache" third.txt
! grep -q "$dir " third.txt

# A bad key is an error naming it.
if "$bin" prepare "$src/configs/base.json" "${common[@]}" --set data.augment.copiez=2 2>err.txt; then
  echo "expected an error for data.augment.copiez" >&2
  exit 1
fi
grep -q "copiez" err.txt
echo "prepare.sh: ok"
