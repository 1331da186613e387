#!/usr/bin/env bash
# roadfuse predict runs frames in parallel with several threads (--parallel frames, the default):
# every PNG it writes is byte-identical to --threads 1's, the latency line says how it ran, and a
# bad frame among the others is still a clear error naming its file, with a non-zero exit.
# --parallel network (one frame at a time) and an unknown --parallel value are checked too; its
# progress in a log file is plain lines.
# Usage: predict_parallel.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"

"$bin" synth --out k --frames 5 --seed 3 > /dev/null 2>&1 || fail "synth"
# The demo's size (base 8, depth 4, 64x208): there a 2-thread network gives other last bits than a
# 1-thread one, so the comparison below tells frames in parallel (each on one thread) from a
# 2-thread network; the .npy probabilities carry those bits, the 8-bit PNGs mostly do not.
"$bin" init "$src/configs/demo/early_rgb_adi.json" --out m.safetensors > /dev/null 2>&1 || fail "init"
run() {  # threads out [args...]
  local threads="$1" out="$2"
  shift 2
  "$bin" --threads "$threads" predict m.safetensors --kitti k --split training --out "$out" "$@" > "$out.log" 2>&1 ||
    { cat "$out.log"; fail "predict --threads $threads $*"; }
}
run 1 one --save-arrays
run 2 two --save-arrays
run 2 net --parallel network --save-arrays
grep -q "1 thread(s), one frame at a time" one.log || { cat one.log; fail "1-thread line"; }
grep -q "2 frames in parallel, 1 thread each" two.log || { cat two.log; fail "frames-in-parallel line"; }
grep -q "2 thread(s), one frame at a time" net.log || { cat net.log; fail "--parallel network line"; }
count=0
for f in one/*.png one/overlay/*.png; do
  rel="${f#one/}"
  cmp -s "$f" "two/$rel" || fail "$rel differs between --threads 1 and 2 frames in parallel"
  [ -f "net/$rel" ] || fail "--parallel network did not write $rel"
  count=$((count + 1))
done
[ "$count" -eq 10 ] || fail "expected 5 probability PNGs and 5 overlays, got $count files"
# Into a file (not a terminal), progress is plain lines, as train's: no carriage return, and the
# last frame's line is there.
for log in one.log two.log net.log; do
  ! grep -q $'\r' "$log" || { cat -A "$log" | head; fail "$log holds carriage returns"; }
  grep -q "^predict: 5/5 " "$log" || { cat "$log"; fail "$log lacks the last progress line"; }
done
differ=0
for f in one/arrays/*.npy; do
  cmp -s "$f" "two/${f#one/}" || fail "${f#one/} differs between --threads 1 and 2 frames in parallel"
  cmp -s "$f" "net/${f#one/}" || differ=$((differ + 1))
done
[ "$differ" -gt 0 ] || fail "the 2-thread network gave the 1-thread bits on every frame: this test no longer tells frames in parallel from it (take a bigger model)"

# A truncated scan in the middle of the frames: the error names it; the exit is not 0.
head -c 10 k/training/velodyne/umm_000000.bin > cut.bin && mv cut.bin k/training/velodyne/umm_000000.bin
set +e
"$bin" --threads 2 predict m.safetensors --kitti k --split training --out bad > bad.log 2>&1
status=$?
"$bin" --threads 2 predict m.safetensors --kitti k --split training --out x --parallel sometimes > x.log 2>&1
status_x=$?
set -e
[ $status -ne 0 ] || fail "a truncated .bin was accepted"
grep -q "velodyne/umm_000000.bin" bad.log || { cat bad.log; fail "the error does not name the file"; }
[ $status_x -ne 0 ] || fail "--parallel sometimes was accepted"
grep -q "frames" x.log && grep -q "network" x.log || { cat x.log; fail "the --parallel error does not list the values"; }
echo "predict_parallel: ok"
