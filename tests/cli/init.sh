#!/usr/bin/env bash
# roadfuse init: the initial weights of a config's model as an epoch-0 checkpoint. The same config
# and seed give the same bytes, another seed other weights, the header has the format and epoch 0
# (tests/data/torch/ starts from such files); a wrong key and an unwritable output are errors
# that name them and write nothing.
# Usage: init.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
cfg="$src/configs/demo/cross_rgb_adi.json"

"$bin" init "$cfg" --set model.base=4 --set model.depth=2 --out a.safetensors > a.log 2>&1 || { cat a.log; fail "init"; }
grep -q "a.safetensors: initial .* model, [0-9]* parameters (train.seed 0)" a.log || { cat a.log; fail "init message"; }
"$bin" init "$cfg" --set model.base=4 --set model.depth=2 --out b.safetensors > /dev/null 2>&1 || fail "init again"
cmp -s a.safetensors b.safetensors || fail "same config and seed, different files"
"$bin" init "$cfg" --set model.base=4 --set model.depth=2 --set train.seed=1 --out c.safetensors > /dev/null 2>&1 || fail "init seed 1"
cmp -s a.safetensors c.safetensors && fail "another seed gave the same weights"
# The header: roadfuse's format, epoch 0, the resolved config.
head -c 4096 a.safetensors | grep -q '"format":"roadfuse-1"' || fail "no format key"
head -c 4096 a.safetensors | grep -q '"epoch":"0"' || fail "not epoch 0"

set +e
"$bin" init "$cfg" --set model.bsae=4 --out d.safetensors > d.log 2>&1
status=$?
set -e
[ $status -ne 0 ] || fail "a wrong key was accepted"
grep -q "model.bsae" d.log || { cat d.log; fail "the error does not name the key"; }
[ ! -e d.safetensors ] || fail "wrote a file for a bad config"
set +e
"$bin" init "$cfg" --out no/such/dir/e.safetensors > e.log 2>&1
status=$?
set -e
[ $status -ne 0 ] || fail "an unwritable output was accepted"
grep -q "no/such/dir/e.safetensors" e.log || { cat e.log; fail "the error does not name the path"; }
echo "init: ok"
