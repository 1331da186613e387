#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz/fuzz_*.cpp) with clang 14 in build-fuzz/ (or
# $ROADFUSE_BUILD_DIR-fuzz) and runs each for SECONDS (default 60), starting from the seeds in
# tests/fuzz/corpus/<target>/. Exits non-zero on a finding: a crash, a sanitizer report, an
# uncaught non-std exception, a timeout or an out-of-memory. Installs clang when it is missing
# (the normal build and scripts/test.sh do not need it). docs/RELIABILITY.md has the details.
#   scripts/fuzz.sh [SECONDS] [TARGET...]     e.g. scripts/fuzz.sh 120 pcd calib
#
# Seeds listed in tests/fuzz/known_findings.txt reproduce a known, reported bug: they are kept out
# of the fuzzing runs (they would stop the run at once) and replayed on their own; a known seed that
# still crashes is reported but is not a failure, one that no longer crashes should be unlisted.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${ROADFUSE_BUILD_DIR:-$root/build}-fuzz"
seconds="${1:-60}"
[ $# -gt 0 ] && shift
case "$seconds" in ''|*[!0-9]*) echo "fuzz.sh: SECONDS must be a number, got '$seconds'" >&2; exit 2 ;; esac

# --- clang 14 + libFuzzer runtime + libomp (OpenMP for clang), only when missing ---
"$root/scripts/setup.sh" clang-14 libclang-rt-14-dev libomp-14-dev

# --- build ---
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  for src in "$root"/tests/fuzz/fuzz_*.cpp; do
    stem="$(basename "$src" .cpp)"
    targets+=("${stem#fuzz_}")
  done
fi
CXX=clang++-14 cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DROADFUSE_FUZZ=ON \
  -DROADFUSE_BUILD_TESTS=OFF -DROADFUSE_BUILD_BENCH=OFF >/dev/null
build_args=()
for t in "${targets[@]}"; do build_args+=(--target "fuzz_$t"); done
cmake --build "$build" -j "$(nproc)" "${build_args[@]}"

# --- run ---
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
known_file="$root/tests/fuzz/known_findings.txt"
is_known() {  # is_known TARGET FILE
  [ -f "$known_file" ] && grep -v '^#' "$known_file" | awk '{print $1}' | grep -qxF "$1/$2"
}
failed=()
summary=()
for t in "${targets[@]}"; do
  bin="$build/fuzz_$t"
  seeds="$root/tests/fuzz/corpus/$t"
  work="$build/corpus/$t"        # grows run after run; not committed
  findings="$build/findings/$t"  # crash-*, oom-*, timeout-*, leak-* inputs
  log="$build/logs/$t.log"
  mkdir -p "$work" "$findings" "$(dirname "$log")"
  known=()
  if [ -d "$seeds" ]; then
    for f in "$seeds"/*; do
      name="$(basename "$f")"
      if is_known "$t" "$name"; then known+=("$f"); else cp -f "$f" "$work/"; fi
    done
  fi
  echo "=== fuzz_$t: ${seconds}s (log: $log)" >&2
  status=0
  "$bin" "$work" -max_total_time="$seconds" -timeout=20 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$findings/" >"$log" 2>&1 || status=$?
  execs="$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1 || true)"
  if [ "$status" -ne 0 ]; then
    failed+=("$t")
    summary+=("fuzz_$t: FINDING after ${execs:-?} executions (exit $status), input in $findings/")
    grep -E '^==[0-9]+==ERROR|SUMMARY:|runtime error|Test unit written|fuzz: invariant|terminate called' "$log" | head -8 >&2 || true
  else
    summary+=("fuzz_$t: ok, ${execs:-?} executions in ${seconds}s, corpus $(ls "$work" | wc -l) inputs")
  fi
  for f in "${known[@]}"; do
    if ROADFUSE_FUZZ_STRICT=1 "$bin" "$f" >"$log.known" 2>&1; then
      summary+=("  known seed $t/$(basename "$f"): no longer fails; remove it from tests/fuzz/known_findings.txt")
    else
      summary+=("  known seed $t/$(basename "$f"): still fails (known, see tests/fuzz/known_findings.txt)")
    fi
  done
done
echo >&2
printf '%s\n' "${summary[@]}" >&2
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz.sh: findings in: ${failed[*]}" >&2
  exit 1
fi
