#!/usr/bin/env bash
# Regenerates tests/data/torch/ (the PyTorch-golden fixtures) with Debian's python3-torch:
# installs it (scripts/setup.sh), builds roadfuse, runs scripts/make_torch_fixtures.py.
# Building and testing never need this: the fixtures are committed.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh python3-torch python3-numpy
bash scripts/build.sh roadfuse >/dev/null
# Debian's interpreter: python3-torch is installed for it (a python3 earlier on PATH may lack it).
/usr/bin/python3 scripts/make_torch_fixtures.py --roadfuse build/roadfuse --out tests/data/torch "$@"
