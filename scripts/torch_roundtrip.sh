#!/usr/bin/env bash
# roadfuse checkpoints in and out of PyTorch, end to end (scripts/torch_roundtrip.py says what is
# checked): installs python3-torch (scripts/setup.sh), builds roadfuse, trains two tiny cross-fusion
# models with batch norm on a small synthetic set (1 and 2 epochs), then checks probabilities on
# the real KITTI frame in tests/data/kitti, `eval` of a PyTorch-saved model, `train --resume` from
# a PyTorch-written checkpoint, and the errors for bad tensors. ctest does not need this.
# Usage: scripts/torch_roundtrip.sh [WORK_DIR]   (default: a temporary folder, removed after)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh" python3-torch python3-numpy
bash "$root/scripts/build.sh" roadfuse >/dev/null
bin="$root/build/roadfuse"
if [ $# -ge 1 ]; then
  work="$1"; mkdir -p "$work"
else
  work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT
fi
work="$(cd "$work" && pwd)"
"$bin" synth --out "$work/ds" --frames 12 --seed 3 --width 208 --height 64 >/dev/null
config="$root/configs/demo/cross_rgb_adi.json"
sets=(data.root="$work/ds" data.cache_dir="$work/cache" data.augment.mode=none data.test_frames=89
      data.height=64 data.width=208 model.base=4 model.depth=2 model.batch_norm=true
      train.schedule=constant train.batch=2 eval.pictures=0 eval.bev=false)
set_args=()
for s in "${sets[@]}"; do set_args+=(--set "$s"); done
for epochs in 2 1; do
  name=$([ "$epochs" = 2 ] && echo two || echo one)
  "$bin" --threads 1 train "$config" "${set_args[@]}" --set train.epochs=$epochs \
    --out "$work/runs/$name" > "$work/train_$name.log" 2>&1 || { cat "$work/train_$name.log"; exit 1; }
done
py_sets=()
for s in "${sets[@]}"; do py_sets+=(--set "$s"); done
# Debian's interpreter: python3-torch is installed for it (a python3 earlier on PATH may lack it).
/usr/bin/python3 "$root/scripts/torch_roundtrip.py" --roadfuse "$bin" --work "$work" \
  --kitti "$root/tests/data/kitti" --config "$config" "${py_sets[@]}"
