#!/usr/bin/env bash
# roadfuse compare: two tiny cv runs made separately on the same folds and test frames are
# compared (summary, pairwise table with the interval, both tests and the bootstrap, the json and
# tex); runs whose folds differ are refused, naming what differs, and write nothing.
# Usage: compare.sh ROADFUSE_BINARY SOURCE_DIR
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"
# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/tiny_model.sh"

tiny_dataset 24 3
common=("${tiny[@]}" --set train.epochs=2 --set data.folds=3 --set data.augment.copies=1 --set eval.pictures=0)
for m in single_rgb single_adi; do
  "$bin" --threads 2 cv "$src/configs/demo/$m.json" "${common[@]}" --out "$m" > "$m.log" 2>&1 \
    || { cat "$m.log"; fail "cv $m"; }
done
"$bin" compare single_rgb single_adi --out cmp > cmp.log 2>&1 || { cat cmp.log; fail "compare"; }
for f in compare.md compare.csv compare.json compare.tex; do [ -s "cmp/$f" ] || fail "compare wrote no $f"; done
grep -q "^## Which differences are real" cmp/compare.md || { cat cmp/compare.md; fail "no pairwise section"; }
grep -q "single_rgb" cmp/compare.md && grep -q "single_adi" cmp/compare.md || fail "a run is missing from the table"
grep -q '"comparisons"' cmp/compare.json || fail "no comparisons in the json"
grep -q '"p_wilcoxon"\|"wilcoxon"' cmp/compare.json || fail "no Wilcoxon test in the json"
[ -s cmp/report.html ] || fail "compare wrote no report.html"
grep -q "^## Provenance" cmp/compare.md || { cat cmp/compare.md; fail "compare.md has no provenance block"; }
json_string_field() { grep -o "\"$1\": *\"[^\"]*\"" cmp/compare.json | head -1 | sed -E 's/.*: *"(.*)"/\1/'; }
[ -n "$(json_string_field commit)" ] || fail "compare.json's provenance has no commit"
# The runs read two caches (rgb, adi): the record holds the hash of their two fingerprints.
fp() { grep -o '"dataset_fingerprint": *"[0-9a-f]*"' "$1" | head -1 | sed -E 's/.*"([0-9a-f]*)"$/\1/'; }
fp_rgb=$(fp single_rgb/report.json) fp_adi=$(fp single_adi/report.json) fp_cmp=$(fp cmp/compare.json)
[ -n "$fp_rgb" ] && [ -n "$fp_adi" ] || fail "the cv runs recorded no dataset fingerprint"
[ "${#fp_cmp}" -eq 16 ] && [ "$fp_cmp" != "$fp_rgb" ] && [ "$fp_cmp" != "$fp_adi" ] \
  || fail "compare.json's dataset fingerprint '$fp_cmp' is not the combination of '$fp_rgb' and '$fp_adi'"
grep -q "\"folder\": *\"$work/single_adi\"" cmp/compare.json || { grep -A3 '"runs"' cmp/compare.json; fail "compare.json does not list the run folders"; }
echo "ok: two cv runs compared"

"$bin" --threads 2 cv "$src/configs/demo/single_alt.json" "${common[@]}" --set data.folds=2 --out alt2 > alt.log 2>&1 \
  || { cat alt.log; fail "cv alt"; }
if "$bin" compare single_rgb alt2 --out refused > refused.log 2>&1; then fail "runs with other folds were compared"; fi
grep -q "splits its frames otherwise" refused.log || { cat refused.log; fail "the refusal does not say what differs"; }
[ ! -e refused ] || fail "a refused compare wrote its folder"
if "$bin" compare single_rgb --out one > one.log 2>&1; then fail "one run was compared"; fi
echo "ok: runs with other folds, and a single run, are refused"
