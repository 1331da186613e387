#!/usr/bin/env bash
# Scale-out figures on this machine (not in ctest; docs/SCALING.md uses them):
#   1. the demo cv (configs/demo/early_rgb_adi.json) as 1 rank x 2 threads and as 2 ranks x 1
#      thread: wall time and training images per second of wall time;
#   2. the data-parallel step of the early RGB+ADI U-Net at 128x416, batch 4, for bases 16, 32,
#      64 (build/bench_scale): compute per rank vs the gradient allreduce, bytes per step, on
#      1 rank x 2 threads and 2 ranks x 1 thread (loopback / shared memory).
# Usage: bench/scale.sh [BUILD_DIR]   (default build/; needs a build with MPI)
#   EPOCHS=15 (the demo's; fewer for a quick look)  FRAMES=200  BASES=16,32,64  REPS=3
#   DATA=datasets/synth (synthesised into a temp folder when missing)
# Prints the machine's load before and after: figures from a loaded machine are not speeds.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$root/build}"
bin="$build/roadfuse"
epochs="${EPOCHS:-15}"
frames="${FRAMES:-200}"
bases="${BASES:-16,32,64}"
reps="${REPS:-3}"
[ -x "$bin" ] && [ -x "$build/bench_scale" ] || { echo "scale.sh: build roadfuse and bench_scale into $build first" >&2; exit 1; }
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# Ranks must not be pinned to one core each when one rank runs 2 threads.
mpirun=(mpirun --bind-to none --oversubscribe)
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
echo "{\"bench\":\"scale\",\"what\":\"load before\",\"loadavg\":\"$(cut -d' ' -f1-3 /proc/loadavg)\",\"cores\":$(nproc)}"

data="${DATA:-$root/datasets/synth}"
if [ ! -d "$data/training" ]; then
  data="$work/ds"
  "$bin" synth --out "$data" --frames "$frames" >/dev/null
fi
cv=(cv "$root/configs/demo/early_rgb_adi.json" --set data.root="$data" --set data.cache_dir="$work/cache"
    --set train.epochs="$epochs")
"$bin" prepare "$root/configs/demo/early_rgb_adi.json" --set data.root="$data" \
  --set data.cache_dir="$work/cache" >/dev/null  # the cache is not part of the timing

# images trained in a cv folder: steps x batch summed over folds (the last batch of an epoch
# may be short, so this slightly overcounts, the same for both runs).
images() { cat "$1"/fold_*/metrics.json | grep -o '"steps": *[0-9]*' | awk -F: '{s += $2} END {print s * 4}'; }
run_cv() {  # name, then the command
  local name="$1"; shift
  local t0 t1
  t0=$(date +%s.%N)
  "$@" --out "$work/$name" > "$work/$name.log" 2>&1 || { cat "$work/$name.log"; exit 1; }
  t1=$(date +%s.%N)
  local n; n=$(images "$work/$name")
  awk -v name="$name" -v t0="$t0" -v t1="$t1" -v n="$n" -v e="$epochs" \
    'BEGIN { t = t1 - t0; printf "{\"bench\":\"scale\",\"what\":\"demo cv\",\"run\":\"%s\",\"epochs\":%d,\"wall_s\":%.1f,\"train_images\":%d,\"images_per_s\":%.1f}\n", name, e, t, n, n / t }'
}
run_cv "1rank_x_2threads" "$bin" --threads 2 "${cv[@]}"
run_cv "2ranks_x_1thread" "${mpirun[@]}" -np 2 "$bin" --threads 1 "${cv[@]}"

ROADFUSE_THREADS=2 "$build/bench_scale" --bases "$bases" --reps "$reps"
"${mpirun[@]}" -np 2 "$build/bench_scale" --bases "$bases" --reps "$reps"
echo "{\"bench\":\"scale\",\"what\":\"load after\",\"loadavg\":\"$(cut -d' ' -f1-3 /proc/loadavg)\"}"
