#!/usr/bin/env bash
# Installs what is missing, builds, and runs every test through ctest.
#   scripts/test.sh             the normal build in build/ (or $ROADFUSE_BUILD_DIR)
#   scripts/test.sh --sanitize  the same suite built with ASan + UBSan (ROADFUSE_SANITIZE=ON) in
#                               build-sanitize/ (or $ROADFUSE_BUILD_DIR-sanitize); docs/RELIABILITY.md
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${ROADFUSE_BUILD_DIR:-$root/build}"
sanitize=0
for arg in "$@"; do
  case "$arg" in
    --sanitize) sanitize=1 ;;
    *) echo "test.sh: unknown argument '$arg' (usage: scripts/test.sh [--sanitize])" >&2; exit 2 ;;
  esac
done
"$root/scripts/setup.sh"
if [ "$sanitize" -eq 0 ]; then
  "$root/scripts/build.sh"
  cd "$build"
  ctest --output-on-failure -j "$(nproc)" --timeout 900
  exit 0
fi

build="$build-sanitize"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DROADFUSE_SANITIZE=ON -DROADFUSE_BUILD_BENCH=OFF >/dev/null
cmake --build "$build" -j "$(nproc)"
# A sanitizer report aborts the test that triggered it (no recovery), so ctest reports it as failed.
# Leak checking stays on; tests/sanitize/ holds suppressions only for reports proven to come from
# third-party internals (each with its reason).
export ASAN_OPTIONS="${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1:strict_string_checks=1:check_initialization_order=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
if [ -f "$root/tests/sanitize/lsan.supp" ]; then
  export LSAN_OPTIONS="${LSAN_OPTIONS:-suppressions=$root/tests/sanitize/lsan.supp:print_suppressions=0}"
fi
cd "$build"
ctest --output-on-failure -j "$(nproc)" --timeout 1800
