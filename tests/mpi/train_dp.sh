#!/usr/bin/env bash
# Data-parallel `mpirun -np 2 roadfuse train` from the command line: rank 0 alone writes the run
# folder and prints the result; the same command twice gives the same bits; a second run with
# --resume finds the run finished; a batch smaller than the rank count is refused. (Equivalence
# with one process, sync_bn, resume after an interrupt and the ranks' mean batch-norm statistics
# are checked in process by tests/mpi/test_distributed.cpp.)
# Usage: train_dp.sh ROADFUSE_BINARY SOURCE_DIR MPIEXEC
set -euo pipefail
# shellcheck source=tests/mpi/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/../cli/lib/tiny_model.sh"
# shellcheck source=tests/cli/lib/provenance.sh
source "$(dirname "${BASH_SOURCE[0]}")/../cli/lib/provenance.sh"

tiny_dataset 12 4
train=(train "$src/configs/demo/early_rgb_adi.json" "${tiny[@]}" --set data.augment.copies=2
       --set model.sync_bn=true --set train.epochs=2 --set train.batch=4 --set train.log_every=1
       --set eval.pictures=0)
"$bin" --threads 1 prepare "$src/configs/demo/early_rgb_adi.json" "${tiny[@]}" --set data.augment.copies=2 >/dev/null
for run in a b; do
  "$mpiexec" -np 2 "$bin" --threads 1 "${train[@]}" --out "$run" > "$run.log" 2>&1 \
    || { cat "$run.log"; fail "mpirun train ($run) failed"; }
done
[ "$(grep -c "best val MaxF" a.log)" -eq 1 ] || { cat a.log; fail "expected rank 0's result line once"; }
! grep -q "^rank 1" a.log || { cat a.log; fail "rank 1 printed progress"; }
for f in last.safetensors best.safetensors metrics.json metrics.jsonl config.resolved.json; do
  [ -s "a/$f" ] || fail "missing a/$f"
  same_apart_from_provenance "a/$f" "b/$f" || fail "a/$f and b/$f differ: data parallelism is not deterministic"
done
grep -q '"sync_bn": true' a/config.resolved.json || fail "the resolved config lacks model.sync_bn"
"$mpiexec" -np 2 "$bin" --threads 1 "${train[@]}" --out a --resume > again.log 2>&1 \
  || { cat again.log; fail "the second run failed"; }
grep -q "already finished" again.log || { cat again.log; fail "the finished run was not recognised"; }
# Fewer samples per batch than ranks: refused before anything is written.
if "$mpiexec" -np 2 "$bin" --threads 1 "${train[@]}" --set train.batch=1 --out small > small.log 2>&1; then
  cat small.log; fail "train.batch 1 on 2 ranks was not refused"
fi
grep -q "train.batch: 1 samples per batch for 2 data-parallel ranks" small.log || { cat small.log; fail "no clear message for batch 1"; }
[ ! -e small/best.safetensors ] || fail "the refused run wrote a checkpoint"
echo "all checks passed"
