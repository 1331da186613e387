#!/usr/bin/env bash
# Global options (--threads) stand before or after the subcommand, and every subcommand's --help
# lists them; a bad value is refused in words wherever it stands.
# Usage: global_options.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"

# The list the program gives for an unknown subcommand: "roadfuse: the subcommands are a, b, ...".
subcommands=$({ "$bin" no-such-subcommand 2>&1 || true; } | sed -n 's/^roadfuse: the subcommands are \(.*\) (roadfuse.*/\1/p' | tr -d ',')
[ -n "$subcommands" ] || fail "no subcommand in roadfuse --help"
for sub in $subcommands; do
  "$bin" "$sub" --help > help.txt 2>&1 || { cat help.txt; fail "$sub --help"; }
  grep -q -- "--threads" help.txt || { cat help.txt; fail "$sub --help does not list --threads"; }
done
echo "ok: every subcommand's --help lists --threads ($(echo $subcommands | wc -w) subcommands)"

cfg="$src/configs/demo/early_rgb_adi.json"
"$bin" --threads 1 init "$cfg" --set model.base=4 --set model.depth=2 --out before.safetensors > b.log 2>&1 \
  || { cat b.log; fail "--threads before the subcommand"; }
"$bin" init "$cfg" --threads 1 --set model.base=4 --set model.depth=2 --out after.safetensors > a.log 2>&1 \
  || { cat a.log; fail "--threads after the subcommand"; }
cmp -s before.safetensors after.safetensors || fail "--threads before and after gave different files"
for where in before after; do
  if [ $where = before ]; then args=(--threads 5000 init "$cfg" --out x.safetensors)
  else args=(init "$cfg" --threads 5000 --out x.safetensors); fi
  if "$bin" "${args[@]}" > bad.log 2>&1; then fail "--threads 5000 ($where) was accepted"; fi
  grep -q "expected a thread count (0: the default): a whole number from 0 to 1024, got \"5000\"" bad.log || { cat bad.log; fail "--threads 5000 ($where): the message does not say what is expected"; }
done
[ ! -e x.safetensors ] || fail "a refused command wrote its output"
echo "ok: --threads before or after the subcommand"
