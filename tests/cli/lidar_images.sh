#!/usr/bin/env bash
# roadfuse lidar-images on the real um_000000 frame: every output exists with the right size,
# the previews carry a colour bar and the ADI's follows --adi-scale, the OUT folder is created,
# and a missing dataset is a clear error.
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
out="$work/nested/out"  # does not exist yet: the command creates it

"$bin" lidar-images --help | grep -q "Example: roadfuse lidar-images"
"$bin" lidar-images --kitti "$src/tests/data/kitti" --frame um_000000 --out "$out" > "$work/log" 2>&1 || {
  cat "$work/log"; exit 1; }
grep -q "18932 points in the image" "$work/log"
for name in alt adi depth intensity sparse_alt; do
  f="$out/um_000000_$name.npy"
  test -f "$f"
  head -c 6 "$f" | od -An -c | grep -q "N   U   M   P   Y"
  head -c 128 "$f" | grep -aq "'descr': '<f4', 'fortran_order': False, 'shape': (375, 1242)"
  test "$(stat -c %s "$f")" -eq $((128 + 375 * 1242 * 4))
done
head -c 128 "$out/um_000000_valid.npy" | grep -aq "'descr': '|u1'"
test "$(stat -c %s "$out/um_000000_valid.npy")" -eq $((128 + 375 * 1242))
for name in alt adi depth intensity overlay; do
  test -s "$out/um_000000_$name.png"
done
# The previews carry a colour bar below the map (44 rows); the ADI's is on the scale the model
# reads (--adi-scale, log by default), so the linear one differs.
png_size() { od -An -tu1 -j16 -N8 "$1" | awk '{print ($1*16777216 + $2*65536 + $3*256 + $4) "x" ($5*16777216 + $6*65536 + $7*256 + $8)}'; }
for name in alt adi depth intensity; do
  size=$(png_size "$out/um_000000_$name.png")
  [ "$size" = "1242x419" ] || { echo "$name preview is $size, expected 1242x419 (the map and its colour bar)"; exit 1; }
done
"$bin" lidar-images --kitti "$src/tests/data/kitti" --frame um_000000 --out "$work/linear" --adi-scale linear > "$work/log" 2>&1 || {
  cat "$work/log"; exit 1; }
if cmp -s "$out/um_000000_adi.png" "$work/linear/um_000000_adi.png"; then
  echo "the log and linear ADI previews are the same"; exit 1
fi
cmp -s "$out/um_000000_alt.png" "$work/linear/um_000000_alt.png" || { echo "--adi-scale changed the ALT preview"; exit 1; }

# --grid makes the maps on the network's grid (data.lidar.resolution "network"): 416x128 arrays.
"$bin" lidar-images --kitti "$src/tests/data/kitti" --frame um_000000 --out "$work/grid" --grid 416x128 > "$work/log" 2>&1 || {
  cat "$work/log"; exit 1; }
grep -q "um_000000 416x128: 18932 points in the image" "$work/log"
head -c 128 "$work/grid/um_000000_adi.npy" | grep -aq "'shape': (128, 416)"
test -s "$work/grid/um_000000_overlay.png"
if "$bin" lidar-images --kitti "$src/tests/data/kitti" --frame um_000000 --out "$work/g2" --grid 416 2> "$work/err"; then
  echo "expected --grid 416 to fail"; exit 1
fi
grep -q "WIDTHxHEIGHT" "$work/err"
if "$bin" lidar-images --kitti "$out/no_such_dataset" --frame um_000000 --out "$out/x" 2> "$work/err"; then
  echo "expected a missing dataset to fail"; exit 1
fi
grep -q "data_road_velodyne.zip" "$work/err"
grep -q "roadfuse synth" "$work/err"
# A frame whose scan is empty: a warning by default, an error with --strict (nothing written).
kitti="$work/kitti"
mkdir -p "$kitti/training"
cp -r "$src/tests/data/kitti/training/image_2" "$src/tests/data/kitti/training/calib" "$kitti/training/"
mkdir -p "$kitti/training/velodyne"
: > "$kitti/training/velodyne/um_000000.bin"
"$bin" lidar-images --kitti "$kitti" --frame um_000000 --out "$work/empty" > /dev/null 2> "$work/err"
grep -q "warning: frame um_000000: .*velodyne/um_000000.bin has 0 points" "$work/err"
if "$bin" lidar-images --kitti "$kitti" --frame um_000000 --out "$work/strict" --strict 2> "$work/err"; then
  echo "expected --strict to refuse a frame without LiDAR points"; exit 1
fi
grep -q "error: frame um_000000: .*0 points.*--strict" "$work/err"
test ! -e "$work/strict"
echo "cli lidar_images: ok"
