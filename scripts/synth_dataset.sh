#!/usr/bin/env bash
# Sourced by run.sh, ablation_demo.sh and robustness_demo.sh: one definition of the embedded
# default dataset and of when it is regenerated.
#
# ensure_synth_dataset BIN DATASET FRAMES [SYNTH_ARGS]
#   Writes `roadfuse synth --frames FRAMES --seed 0 SYNTH_ARGS` to DATASET unless DATASET/.complete
#   already names the same frame count, generator version and extra arguments (a dataset an
#   earlier roadfuse wrote is not the default any more). The marker is written last, so a killed
#   synthesis is redone on the next run.
ensure_synth_dataset() {
  local bin="$1" dataset="$2" frames="$3" synth_args="${4:-}"
  local marker
  marker="$frames frames, generator $("$bin" synth --generator)${synth_args:+, $synth_args}"
  if [ ! -f "$dataset/.complete" ] || [ "$(cat "$dataset/.complete")" != "$marker" ]; then
    rm -rf "$dataset"
    # shellcheck disable=SC2086  # the extra arguments are words
    "$bin" synth --out "$dataset" --frames "$frames" --seed 0 $synth_args
    echo "$marker" > "$dataset/.complete"
  fi
}
