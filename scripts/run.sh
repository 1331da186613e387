#!/usr/bin/env bash
# The main job: install what is missing, build, synthesise the embedded default dataset
# (KITTI road layout), run a 5-fold cross-validation of early fusion RGB+ADI and print the report.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${ROADFUSE_BUILD_DIR:-$root/build}"
config="${1:-configs/demo/early_rgb_adi.json}"
out="${ROADFUSE_RUN_DIR:-runs/demo_cv}"
frames="${ROADFUSE_SYNTH_FRAMES:-200}"

"$root/scripts/setup.sh"
"$root/scripts/build.sh" roadfuse  # the tool only; scripts/test.sh builds the tests
bin="$build/roadfuse"
cd "$root"
# shellcheck source=scripts/synth_dataset.sh
source "$root/scripts/synth_dataset.sh"

ensure_synth_dataset "$bin" datasets/synth "$frames"

"$bin" cv "$config" --out "$out"
echo
cat "$out/report.md"
