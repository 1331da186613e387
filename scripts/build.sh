#!/usr/bin/env bash
# Configures and builds roadfuse into build/ (or $ROADFUSE_BUILD_DIR).
# With arguments, builds only those targets (e.g. `scripts/build.sh roadfuse`); else everything.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${ROADFUSE_BUILD_DIR:-$root/build}"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
targets=()
for t in "$@"; do targets+=(--target "$t"); done
cmake --build "$build" -j "$(nproc)" "${targets[@]}"
