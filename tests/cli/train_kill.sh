#!/usr/bin/env bash
# A kill at any moment of a tiny run's writes leaves a run folder that --resume finishes with
# the same bytes as an uninterrupted run: weights, optimizer state, logs and test metrics.
# ROADFUSE_FAULT_AT=K (nn/atomic_file.h) ends the process with _exit(137), as kill -9 would,
# right after the K-th change its atomic writes make on disk (a temp file created, its bytes
# written, a rename, a file removed). The uninterrupted run lists its points
# (ROADFUSE_FAULT_TRACE=1); the test kills at every point of the checkpoints (model and optimizer
# files, last and best, both epochs, the removal of the older pair) and at the first point of
# each kind for the other files (metrics logs, config, metrics.json), whose later writes are the
# same code again. ROADFUSE_KILL_ALL=1 kills at every point.
# Usage: train_kill.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/tiny_model.sh"
# shellcheck source=tests/cli/lib/provenance.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/provenance.sh"

tiny_dataset 12 5
# Two epochs of one step each: every kind of save happens at least twice (a step log,
# an epoch log, best, the last pair replacing an older pair), and the test scoring.
train=("$bin" --threads 1 train "$src/configs/demo/early_rgb_adi.json" "${tiny[@]}"
       --set data.width=104 --set data.augment.copies=2 --set train.epochs=2 --set train.batch=64
       --set train.log_every=1 --set eval.pictures=0)
# The first run fills the sample cache, so that every later run makes the same writes.
"${train[@]}" --out warm > warm.log 2>&1 || { cat warm.log; fail "the first run failed"; }
rm -rf warm
ROADFUSE_FAULT_TRACE=1 "${train[@]}" --out ref > ref.log 2>&1 || { cat ref.log; fail "the uninterrupted run failed"; }
files=(last.safetensors best.safetensors metrics.jsonl metrics.csv metrics.json config.resolved.json)
ref_optim=$(cd ref && ls last.optim.step*.safetensors)
# "K what file" per point, the pid dropped from temp names.
grep -o 'fault point [0-9]*: after .*' ref.log | sed -E "s|^fault point ([0-9]+): after (.*) ref/(.*)|\1 \2 \3|; s|\.tmp\.[0-9]+$|.tmp|" > points
total=$(wc -l < points)
[ "$total" -gt 20 ] || { cat ref.log; fail "only $total fault points: is ROADFUSE_FAULT_TRACE honoured?"; }
if [ "${ROADFUSE_KILL_ALL:-0}" = 1 ]; then
  chosen=$(cut -d' ' -f1 points)
else
  chosen=$(awk '{ kind = $0; sub(/^[0-9]+ /, "", kind) }
                $NF ~ /safetensors/ || !seen[kind]++ { print $1 }' points)
fi

# same_as_ref DIR: the run folder holds exactly the reference's files, byte for byte apart from
# the provenance records (their times), which every file that has one must have.
same_as_ref() {
  local f
  for f in "${files[@]}" "$ref_optim"; do
    same_apart_from_provenance "ref/$f" "$1/$f" || { ls -la "$1"; fail "$1: $f differs from the uninterrupted run"; }
  done
  for f in last.safetensors best.safetensors metrics.json; do
    grep -q provenance "$1/$f" || fail "$1: $f has no provenance record"
  done
  [ "$(ls "$1" | sort)" = "$(ls ref | sort)" ] || { ls -la "$1"; fail "$1: other files than ref/ (leftovers?)"; }
}

n=0
for k in $chosen; do
  run="run_$k"
  point=$(awk -v k="$k" '$1 == k { $1 = ""; print substr($0, 2) }' points)
  status=0
  ROADFUSE_FAULT_AT=$k "${train[@]}" --out "$run" > "kill_$k.log" 2>&1 || status=$?
  [ "$status" -eq 137 ] || { cat "kill_$k.log"; fail "K=$k ($point): exit $status, expected the injected 137"; }
  grep -q "fault point $k: .*killed" "kill_$k.log" || { cat "kill_$k.log"; fail "K=$k: killed elsewhere"; }
  "${train[@]}" --out "$run" --resume > "resume_$k.log" 2>&1 \
    || { cat "resume_$k.log"; fail "K=$k (after $point): --resume failed"; }
  same_as_ref "$run"
  echo "ok: K=$k/$total, killed after $point: --resume finished with the uninterrupted run's bytes"
  rm -rf "$run"
  n=$((n + 1))
done
echo "all $n of $total kill points passed"
