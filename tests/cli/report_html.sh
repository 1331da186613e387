#!/usr/bin/env bash
# report.html of a tiny cv, a tiny ablation and a comparison of two of its runs, opened in headless Chromium: the page runs
# without a script or console error, requests nothing outside itself (the host resolver maps
# every name to nowhere, and the page lists what it loaded in #page-check), shows its tables
# and charts, and its screenshot is not blank. A page with an outside picture and a script error
# is caught, so the check is known to work. Skipped (exit 77) where chromium is absent;
# scripts/setup.sh installs it.
# Usage: report_html.sh ROADFUSE_BINARY SOURCE_DIR, with ROADFUSE_IMAGE_STATS naming the built
# tests/tools/image_stats (ctest sets it).
set -euo pipefail
# shellcheck source=tests/cli/lib/preamble.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/preamble.sh" "$@"

browser="$(command -v chromium || command -v chromium-browser || true)"
if [ -z "$browser" ]; then
  echo "SKIP: no chromium on PATH (scripts/setup.sh installs it)"
  exit 77
fi
stats="${ROADFUSE_IMAGE_STATS:-}"
[ -x "$stats" ] || fail "ROADFUSE_IMAGE_STATS='$stats' does not name the built image_stats helper"

# shellcheck source=tests/cli/lib/tiny_model.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/tiny_model.sh"

tiny_dataset 12 3
common=("${tiny[@]}" --set data.folds=2 --set train.epochs=2 --set train.log_every=1 --set eval.pictures=3)
"$bin" --threads 2 cv "$src/configs/demo/early_rgb_adi.json" "${common[@]}" --out cv > cv.log 2>&1 \
  || { cat cv.log; fail "cv exited non-zero"; }
cat > grid.json <<GRID
{"base": "$src/configs/demo/base.json",
 "runs": [{"name": "single_rgb", "set": {"model": {"topology": "single"}, "data": {"inputs": ["rgb"]}}},
          {"name": "early_rgb_adi", "set": {"model": {"topology": "early"}, "data": {"inputs": ["rgb", "adi"]}}},
          {"name": "attention_rgb_adi", "set": {"model": {"topology": "attention"}, "data": {"inputs": ["rgb", "adi"]}}}]}
GRID
"$bin" --threads 2 ablate grid.json "${common[@]}" --out ab > ab.log 2>&1 || { cat ab.log; fail "ablate exited non-zero"; }
# Two of the ablation's runs compared as runs made separately: their folds are in their own folders.
"$bin" compare ab/single_rgb ab/early_rgb_adi --out cmp > cmp.log 2>&1 || { cat cmp.log; fail "compare exited non-zero"; }

# The overlays cover every category of the test split (3 pictures: one of each).
for c in um umm uu; do
  ls cv/fold_0/pictures/"${c}"_0*_overlay.png > /dev/null 2>&1 || fail "no $c overlay in cv/fold_0/pictures"
done
[ -s cv/fold_0/pictures/pr_curve_bev.png ] || fail "no BEV PR-curve picture"

# Statically: no src= or href= but data: URIs and anchors, no <link>, no @import, no url() of a file.
for page in cv/report.html ab/report.html cmp/report.html; do
  [ -s "$page" ] || fail "missing $page"
  outside=$(grep -oiE "(src|href)[[:space:]]*=[[:space:]]*[\"']?[^\"' >]*" "$page" | grep -viE "=[[:space:]]*[\"']?(data:|#)" || true)
  [ -z "$outside" ] || fail "$page refers outside itself: $outside"
  ! grep -qiE "<link|@import|url\([[:space:]]*[\"']?[^d\"' ]" "$page" || fail "$page loads a style sheet or a url()"
done
echo "ok: cv, ablate and compare wrote self-contained report.html pages"

# Chromium, without network (every host name resolves to nothing) and with its own profile.
run_browser() {  # OUTPUT_LOG ARGS...
  local log="$1"
  shift
  HOME="$work/home" timeout 120 "$browser" --headless --disable-gpu --no-sandbox --no-first-run \
    --user-data-dir="$work/profile" --host-resolver-rules="MAP * ~NOTFOUND" \
    --enable-logging=stderr --v=0 "$@" 2>> "$log"
}
mkdir -p "$work/home"

# PAGE NAME: the DOM after load (NAME.dom), the log (NAME.log), a screenshot (NAME.png).
render() {
  run_browser "$2.log" --virtual-time-budget=5000 --dump-dom "file://$work/$1" > "$2.dom" \
    || { cat "$2.log"; fail "chromium could not load $1"; }
  run_browser "$2.log" --hide-scrollbars --window-size=1280,1800 --screenshot="$work/$2.png" "file://$work/$1" \
    > /dev/null || { cat "$2.log"; fail "chromium could not take a screenshot of $1"; }
  [ -s "$2.png" ] || fail "no screenshot of $1"
}

# The page's self-check: data-errors and data-resources, as its load handler set them.
page_check() { grep -o '<pre id="page-check"[^>]*>' "$1.dom" || true; }

for name in cv ab cmp; do
  render "$name/report.html" "$name"
  check=$(page_check "$name")
  [ -n "$check" ] || fail "$name: no #page-check in the DOM"
  echo "$check" | grep -q 'data-errors="0"' || { grep -A5 'id="page-check"' "$name.dom"; fail "$name: script or console errors: $check"; }
  echo "$check" | grep -q 'data-resources="0"' || { grep -A5 'id="page-check"' "$name.dom"; fail "$name: the page loaded resources: $check"; }
  # Chromium's own log: console messages of the page and failed requests.
  ! grep -E 'CONSOLE|net::ERR_|Uncaught' "$name.log" || fail "$name: console messages or failed requests in chromium's log"
  # What the page shows: its tables, the model rows and the charts.
  grep -q '<table class="sortable summary"' "$name.dom" || fail "$name: no summary table"
  grep -q 'early_rgb_adi' "$name.dom" || fail "$name: no early_rgb_adi row"
  [ "$(grep -o '<svg class="chart"' "$name.dom" | wc -l)" -ge 4 ] || fail "$name: fewer than 4 charts"
  grep -q 'data:image/jpeg;base64,' "$name.dom" || fail "$name: no overlay picture"
  # Not blank: many colours, no colour covering nearly everything.
  read -r width height colours dominant < <("$stats" "$name.png") || fail "$name: cannot read the screenshot"
  [ "$width" = 1280 ] && [ "$height" = 1800 ] || fail "$name: screenshot is ${width}x${height}"
  [ "$colours" -ge 64 ] || fail "$name: the screenshot has only $colours colours (blank?)"
  awk -v d="$dominant" 'BEGIN { exit !(d < 0.97) }' || fail "$name: one colour covers $dominant of the screenshot (blank?)"
  echo "ok: $name/report.html in chromium: no error, no request, $colours colours"
done
grep -q '<table class="matrix">' ab.dom || fail "ab: no topology x inputs matrix"
grep -q 'id="gates"' ab.dom || fail "ab: no attention gates of attention_rgb_adi"
grep -q 'id="comparisons"' cmp.dom || fail "cmp: no section on which differences are real"
grep -q 'id="learning"' cmp.dom || fail "cmp: no learning curves read from the runs' folders"

# The check catches what it is for: a picture from a host and a script error.
sed -e 's|</main>|<img src="http://example.invalid/x.png" alt="x"><script>undefined_function();</script></main>|' \
  cv/report.html > bad.html
run_browser bad.log --virtual-time-budget=5000 --dump-dom "file://$work/bad.html" > bad.dom || fail "chromium on bad.html"
check=$(page_check bad)
echo "$check" | grep -q 'data-errors="0"' && fail "a page with a failed outside load and a script error passed: $check"
grep -q 'failed to load http://example.invalid/x.png' bad.dom || fail "bad.html: the failed outside request is not listed"
echo "ok: an outside request and a script error are caught"
