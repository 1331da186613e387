#!/usr/bin/env bash
# The training step on a shared machine (issue 17, part 3; not in ctest). For each model and each
# OpenMP wait policy it measures, side by side in one run, the early-fusion RGB+ADI training step
# at 128x416, batch 4 (build/bench_nn --passes train):
#   quiet     1 and 2 threads, nothing else running;
#   busy      1 and 2 threads beside a busy loop on one core (a fold or a rank on the other core);
#   pair      two 2-thread trainings at once on the machine's cores (two folds, two ranks).
# and prints one JSON line per case, then a summary line per model and policy with the ratios the
# bars are about:
#   busy_2_vs_1  = busy 2-thread step / busy 1-thread step (bar: <= 1, no slower than 1 thread);
#   pair_speed   = quiet 2-thread step / slower pair step (bar: >= 0.40 of the quiet speed).
# Policies: libgomp's default (spin, then sleep), OMP_WAIT_POLICY=PASSIVE, GOMP_SPINCOUNT=10000.
# libgomp reads them at start-up, so each measurement is its own process.
# Usage: bench/shared_machine.sh [BUILD_DIR]  MODELS=early16,early32  REPS=3
# Prints the load before and after: figures from a loaded machine are not speeds.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$root/build}"
bench="$build/bench_nn"
models="${MODELS:-early16,early32}"
reps="${REPS:-3}"
[ -x "$bench" ] || { echo "shared_machine.sh: build bench_nn into $build first" >&2; exit 1; }
echo "{\"bench\":\"shared_machine\",\"what\":\"load before\",\"loadavg\":\"$(cut -d' ' -f1-3 /proc/loadavg)\",\"cores\":$(nproc)}"

busy_pid=""
stop_busy() { if [ -n "$busy_pid" ]; then kill "$busy_pid" 2>/dev/null || true; wait "$busy_pid" 2>/dev/null || true; busy_pid=""; fi; }
trap stop_busy EXIT
start_busy() { (while :; do :; done) & busy_pid=$!; }

# seconds of one training step: step MODEL THREADS POLICY
step() {
  local policy=()
  case "$3" in
    default) ;;
    passive) policy=(OMP_WAIT_POLICY=PASSIVE) ;;
    spin10k) policy=(GOMP_SPINCOUNT=10000) ;;
  esac
  env "${policy[@]}" "$bench" --models "$1" --passes train --reps "$reps" --threads "$2" --no-gemm |
    tail -n 1 | grep -o '"seconds":[0-9.]*' | cut -d: -f2
}
line() { echo "{\"bench\":\"shared_machine\",\"model\":\"$1\",\"policy\":\"$2\",\"case\":\"$3\",\"threads\":$4,\"seconds\":$5}"; }

IFS=, read -r -a model_list <<< "$models"
for model in "${model_list[@]}"; do
  for policy in default passive spin10k; do
    q1=$(step "$model" 1 "$policy"); line "$model" "$policy" quiet 1 "$q1"
    q2=$(step "$model" 2 "$policy"); line "$model" "$policy" quiet 2 "$q2"
    start_busy
    b1=$(step "$model" 1 "$policy"); line "$model" "$policy" busy 1 "$b1"
    b2=$(step "$model" 2 "$policy"); line "$model" "$policy" busy 2 "$b2"
    stop_busy
    out="$(mktemp -d)"
    step "$model" 2 "$policy" > "$out/a" &
    step "$model" 2 "$policy" > "$out/b"
    wait
    pa=$(cat "$out/a"); pb=$(cat "$out/b"); rm -rf "$out"
    line "$model" "$policy" pair_a 2 "$pa"; line "$model" "$policy" pair_b 2 "$pb"
    awk -v m="$model" -v p="$policy" -v q1="$q1" -v q2="$q2" -v b1="$b1" -v b2="$b2" -v pa="$pa" -v pb="$pb" 'BEGIN {
      slow = pa > pb ? pa : pb
      printf "{\"bench\":\"shared_machine\",\"model\":\"%s\",\"policy\":\"%s\",\"quiet_2_vs_1\":%.3f,\"busy_2_vs_1\":%.3f,\"pair_speed\":%.3f,\"busy_bar_met\":%s,\"pair_bar_met\":%s}\n",
             m, p, q2 / q1, b2 / b1, q2 / slow, (b2 <= b1 ? "true" : "false"), (q2 / slow >= 0.40 ? "true" : "false") }'
  done
done
echo "{\"bench\":\"shared_machine\",\"what\":\"load after\",\"loadavg\":\"$(cut -d' ' -f1-3 /proc/loadavg)\"}"
