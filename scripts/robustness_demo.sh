#!/usr/bin/env bash
# The robustness demo (docs/ROBUSTNESS.md) on the default synthetic dataset (what scripts/run.sh
# synthesises): fold 0 of the demo configs single RGB, single ADI, early, late, cross and
# attention RGB+ADI, and early RGB+ADI trained with modality dropout 0.25, then `roadfuse
# robustness` with every corruption at severities 1-5 on their test split, and the table. 25 min 49 s
# on an idle 2-core AVX2 machine before the scoring was parallelised, 8 min 26 s on a Zen 5
# (AVX-512) after it, both when the demo trained 15 epochs; now 30, so the training takes twice as
# long (docs/ROBUSTNESS.md).
#   ROADFUSE_SYNTH_FRAMES (200), ROADFUSE_DATASET (datasets/synth), ROADFUSE_RUN_DIR
#   (runs/robustness_demo), ROADFUSE_BUILD_DIR, ROADFUSE_CORRUPTIONS (all), ROADFUSE_SEVERITIES (1-5).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${ROADFUSE_BUILD_DIR:-$root/build}"
frames="${ROADFUSE_SYNTH_FRAMES:-200}"
dataset="${ROADFUSE_DATASET:-datasets/synth}"
out="${ROADFUSE_RUN_DIR:-runs/robustness_demo}"
corruptions="${ROADFUSE_CORRUPTIONS:-all}"
severities="${ROADFUSE_SEVERITIES:-1-5}"
models=(single_rgb single_adi early_rgb_adi late_rgb_adi cross_rgb_adi attention_rgb_adi early_rgb_adi_modality_dropout)

"$root/scripts/setup.sh"
"$root/scripts/build.sh" roadfuse
bin="$build/roadfuse"
cd "$root"
# shellcheck source=scripts/synth_dataset.sh
source "$root/scripts/synth_dataset.sh"

ensure_synth_dataset "$bin" "$dataset" "$frames"

mkdir -p "$out"
rm -rf "${out:?}/robustness"
for m in "${models[@]}"; do
  rm -rf "${out:?}/$m"
  "$bin" train "configs/demo/$m.json" --fold 0 --set "data.root=$dataset" --out "$out/$m"
done

"$bin" robustness --run "$out" --corruptions "$corruptions" --severities "$severities" --out "$out/robustness"
echo
sed -n '/^## MaxF, perspective view/,/^## Per severity/p' "$out/robustness/robustness.md" | sed '$d'
