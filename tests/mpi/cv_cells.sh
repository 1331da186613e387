#!/usr/bin/env bash
# Distributed cv and ablate (mpirun -np 2): the reports are byte-identical to one process's with
# the same threads per run (apart from their provenance records: times, ranks); a rank killed
# mid-run fails the job with a message, and running the same command again resumes (finished
# folds skipped, half-done ones from their checkpoint) and ends with the same report; a failed
# ablation run is in the table and the others train.
# Usage: cv_cells.sh ROADFUSE_BINARY SOURCE_DIR MPIEXEC
set -euo pipefail
# shellcheck source=tests/mpi/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/../cli/lib/tiny_model.sh"
# shellcheck source=tests/cli/lib/provenance.sh
source "$(dirname "${BASH_SOURCE[0]}")/../cli/lib/provenance.sh"

tiny_dataset 12 3
# 3 folds on 2 ranks: one rank trains two folds. One thread per run in both runs.
cv=(cv "$src/configs/demo/early_rgb_adi.json" "${tiny[@]}" --set data.folds=3
    --set data.augment.copies=2 --set train.epochs=3 --set train.log_every=1 --set eval.pictures=1)
"$bin" --threads 1 "${cv[@]}" --out one > one.log 2>&1 || { cat one.log; fail "single-process cv failed"; }

same_report() {
  local f
  for f in report.md report.csv report.json config.resolved.json fold_0/metrics.json \
           fold_1/metrics.json fold_2/metrics.json fold_2/last.safetensors; do
    same_apart_from_provenance "one/$f" "$1/$f" || fail "$1/$f differs from the single-process run"
  done
}

# Without the cache: the two ranks meet an unbuilt cache; one builds it, the other waits.
rm -rf cache
"$mpiexec" -np 2 "$bin" --threads 1 "${cv[@]}" --out two > two.log 2>&1 \
  || { cat two.log; fail "mpirun cv failed"; }
same_report two
[ "$(grep -c "report written" two.log)" -eq 1 ] || { cat two.log; fail "expected one 'report written' line (rank 0's)"; }
grep -q "^rank 1/2: early_rgb_adi fold" two.log || { cat two.log; fail "rank 1 trained no fold"; }
[ "$(ls cache | grep -vc '\.lock$')" -eq 1 ] || { ls -la cache; fail "expected one cache folder"; }
# Rank 0 keeps the whole job's ETA: after each cell, and on its own progress lines.
grep -q "^rank 0: cv 1/3 cells done, [0-9] running, [0-9] left, ETA .* (2 ranks)" two.log \
  || { cat two.log; fail "rank 0 printed no overall ETA when the first cell ended"; }
grep -q "^rank 0: cv 3/3 cells done, 0 running, 0 left, ETA 0s (2 ranks)" two.log \
  || { cat two.log; fail "rank 0's last overall line should say all cells are done"; }
grep -q "^rank 0/2: early_rgb_adi fold .*| cv [0-9]/3 cells done, [0-9] running, [0-9] left, ETA " two.log \
  || { cat two.log; fail "rank 0's progress lines carry no overall ETA"; }
echo "ok: 2 ranks give the single-process report, byte for byte, with an overall ETA"

# Rank 1 dies (as kill -9 would: ROADFUSE_FAULT_AT ends it with _exit(137)) at its 50th on-disk
# write: in its first fold, during epoch 2, after the checkpoint of epoch 1 (a fold writes 42
# points up to that checkpoint: the fresh log, the config, 3 steps, the epoch record, best, last).
status=0
"$mpiexec" -np 1 "$bin" --threads 1 "${cv[@]}" --out killed : \
           -np 1 env ROADFUSE_FAULT_AT=50 "$bin" --threads 1 "${cv[@]}" --out killed \
  > killed.log 2>&1 || status=$?
[ "$status" -ne 0 ] || { cat killed.log; fail "the job with a dead rank exited 0"; }
point=$(grep -o "fault point 50: .*killed" killed.log) || { cat killed.log; fail "rank 1 was not killed by the fault"; }
grep -qE "exited with non-zero status|exited on signal" killed.log || { cat killed.log; fail "no message about the dead rank"; }
[ ! -e killed/report.md ] || fail "a report was written although a rank died"
k=$(echo "$point" | sed -E 's|.*killed/fold_([0-9]+)/.*|\1|')
[ -s "killed/fold_$k/last.safetensors" ] && [ ! -e "killed/fold_$k/metrics.json" ] \
  || { ls -la "killed/fold_$k"; fail "fold $k of the dead rank should be half done"; }
echo "ok: a dead rank fails the job (exit $status), leaving fold $k half done"

"$mpiexec" -np 2 "$bin" --threads 1 "${cv[@]}" --out killed > resumed.log 2>&1 \
  || { cat resumed.log; fail "the rerun failed"; }
same_report killed
# The half-done fold continued from its epoch-1 checkpoint instead of starting again.
label="early_rgb_adi fold $((k + 1))/3"
grep -q "$label epoch 2/3 done" resumed.log && ! grep -q "$label epoch 1/3 done" resumed.log \
  || { cat resumed.log; fail "fold $k did not resume from its checkpoint"; }
echo "ok: the rerun resumes fold $k and gives the same report"

# Distributed ablate: the same table, a failed run reported in it while the other runs train.
cat > grid.json <<GRID
{"base": "$src/configs/demo/base.json",
 "runs": [{"name": "single_rgb", "set": {"model": {"topology": "single"}, "data": {"inputs": ["rgb"]}}},
          {"name": "no_test_frames", "set": {"model": {"topology": "early"}, "data": {"inputs": ["rgb", "adi"], "test_frames": 11}}},
          {"name": "late_rgb_adi", "set": {"model": {"topology": "late"}, "data": {"inputs": ["rgb", "adi"]}}}]}
GRID
ablate=(ablate grid.json "${tiny[@]}" --set data.folds=2 --set data.augment.copies=1
        --set train.epochs=1 --set eval.pictures=0)
status=0
"$bin" --threads 1 "${ablate[@]}" --out ab_one > ab_one.log 2>&1 || status=$?
[ "$status" -eq 1 ] && grep -q "(1 failed run)" ab_one.log \
  || { cat ab_one.log; fail "single-process ablate: exit $status, expected 1 with one failed run"; }
status=0
"$mpiexec" -np 2 "$bin" --threads 1 "${ablate[@]}" --out ab_two > ab_two.log 2>&1 || status=$?
[ "$status" -eq 1 ] && [ "$(grep -c "(1 failed run)" ab_two.log)" -eq 1 ] \
  || { cat ab_two.log; fail "mpirun ablate: exit $status, expected 1 with one failed run"; }
for f in ablation.md ablation.csv ablation.json single_rgb/fold_1/metrics.json late_rgb_adi/fold_0/metrics.json; do
  same_apart_from_provenance "ab_one/$f" "ab_two/$f" || fail "ab_two/$f differs from the single-process ablation"
done
grep -q "no_test_frames\|failed: data.test_frames" ab_two/ablation.md || fail "the failed run is not in the table"
echo "ok: 2 ranks give the single-process ablation table, failed run included"

# Under MPI, a subcommand that is not rank-aware is refused with a clear message.
if "$mpiexec" -np 2 "$bin" synth --out ds2 --frames 2 > synth.log 2>&1; then fail "synth ran under mpirun"; fi
grep -q "runs as one process: start it without mpirun" synth.log || { cat synth.log; fail "no message for synth under mpirun"; }
echo "all checks passed"
