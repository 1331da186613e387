#!/bin/bash
# Side-by-side speed of our engine against a tuned PyTorch and, at inference, ONNX Runtime, on the
# same machine (see bench/README.md).
#
#   bench/compare.sh                # models, 2 rounds
#   ROUNDS=3 LAYERS=1 bench/compare.sh
#
# Environment: THREADS (default: all cores), ROUNDS (alternations, default 2), REPS (timed
# repetitions per figure, default 3), LAYERS=1 (also the per-layer figures), MODELS (default
# early16,early32,late32,cross32,early64), BENCH_NN (a prebuilt bench_nn), OUT (result folder),
# REPORT_ONLY=1 (only print the tables of the results already in OUT, e.g. of an interrupted run),
# BF16 (1: also the bf16 rows, our --precision bf16 against PyTorch's bf16 autocast, with the
# vdpbf16ps peak; default 1 where bench_nn runs bf16, else 0), ORT (0: no ONNX Runtime rows;
# default 1), ORT_DIR and ORT_VERSION (where and which onnxruntime-node npm installs, as for
# scripts/check_onnx.sh; scripts/onnxruntime_node.sh).
# Each model runs in its own process, ours then PyTorch's, round after round (A B A B), so both
# see the same machine load; the peak RSS of a model's process is that of its training step.
# ONNX Runtime rows: `bench_nn --export-onnx` writes the models as ONNX (fusion/onnx_export.h,
# what `roadfuse export --onnx` writes) and bench/ort_infer.js runs them in onnxruntime-node (CPU,
# THREADS intra-op threads, 1 inter-op, sequential, all graph optimisations) at batch 1 and 4,
# each batch ours then ONNX Runtime's, every one in its own process, inside the same rounds. Without
# node, npm, the npm registry or ONNX support in bench_nn they are skipped, saying so.
# Every fp32 share is of the fp32 FMA peak (bench_nn's vfmadd231ps loop on every thread), the
# bf16 ones of the vdpbf16ps peak; the sgemm 2048^2 rates are printed as information.
# Prints ratio tables (ratio = the other side's time / our time, > 1 means we are faster) and, as
# the last line, one JSON object with the training and inference ratios per model.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
THREADS=${THREADS:-$(nproc)}
ROUNDS=${ROUNDS:-2}
REPS=${REPS:-3}
LAYERS=${LAYERS:-0}
MODELS=${MODELS:-early16,early32,late32,cross32,early64}
REPORT_ONLY=${REPORT_ONLY:-0}
ORT=${ORT:-1}
OUT=${OUT:-$(mktemp -d /tmp/roadfuse-compare.XXXXXX)}
PYTHON=/usr/bin/python3  # Debian's interpreter, where python3-torch lives
mkdir -p "$OUT"
log() { echo "compare.sh: $*" >&2; }

# --- the PyTorch side: Debian's python3-torch with OpenBLAS ---
if [ "$REPORT_ONLY" != 1 ]; then
if ! "$PYTHON" -c "import torch" 2>/dev/null || ! ls /usr/lib/x86_64-linux-gnu/openblas-pthread/libblas.so.3 >/dev/null 2>&1; then
  log "installing python3-torch and OpenBLAS (apt-get)"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO=sudo
  # Installing OpenBLAS makes it the system's libblas/liblapack (Debian's alternatives, auto
  # mode); the PyTorch side preloads it anyway, so the system's choice is put back as it was.
  alternative() { update-alternatives --query "$1" 2>/dev/null | awk '/^Value:/ {print $2}'; }
  blas_before=$(alternative libblas.so.3-x86_64-linux-gnu)
  lapack_before=$(alternative liblapack.so.3-x86_64-linux-gnu)
  $SUDO apt-get install -y python3-torch python3-numpy libopenblas0-pthread >&2
  for pair in "libblas.so.3-x86_64-linux-gnu $blas_before" "liblapack.so.3-x86_64-linux-gnu $lapack_before"; do
    read -r name before <<<"$pair"
    if [ -n "${before:-}" ] && [ "$(alternative "$name")" != "$before" ]; then
      $SUDO update-alternatives --set "$name" "$before" >&2 || true
    fi
  done
fi
OPENBLAS=/usr/lib/x86_64-linux-gnu/openblas-pthread/libblas.so.3
[ -f "$OPENBLAS" ] || { log "error: $OPENBLAS not found (package libopenblas0-pthread)"; exit 1; }
# Tuned = OpenBLAS instead of the reference BLAS (preloaded, whatever update-alternatives says),
# OpenBLAS's own CPU detection (no OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE) and glibc malloc on
# transparent huge pages.
torch_side() {
  env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE LD_PRELOAD="$OPENBLAS" \
    GLIBC_TUNABLES=glibc.malloc.hugetlb=1 "$PYTHON" "$ROOT/bench/torch_unet.py" --threads "$THREADS" "$@"
}

# --- our side ---
if [ -z "${BENCH_NN:-}" ]; then
  log "building bench_nn (Release, -j2)"
  cmake -S "$ROOT" -B "$ROOT/build-bench" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$ROOT/build-bench" -j2 --target bench_nn >&2
  BENCH_NN="$ROOT/build-bench/bench_nn"
fi
ours_side() { "$BENCH_NN" --threads "$THREADS" "$@"; }

log "results in $OUT; threads $THREADS, rounds $ROUNDS, reps $REPS"
ours_side --reps 1 > "$OUT/gemm_ours.jsonl"  # the GEMM rate, then the FMA peak
torch_side --reps 1 > "$OUT/gemm_torch.jsonl"
if [ -z "${BF16:-}" ]; then
  if "$BENCH_NN" --no-gemm --precision bf16 >/dev/null 2>&1; then BF16=1; else BF16=0; fi
fi
if [ "$BF16" = 1 ]; then
  ours_side --reps 1 --precision bf16 > "$OUT/dpbf16_ours.jsonl"  # the GEMM, then the vdpbf16ps peak
fi
# --- the ONNX Runtime side: npm's onnxruntime-node on the models bench_nn exports ---
if [ "$ORT" != 0 ]; then
  # shellcheck source=scripts/onnxruntime_node.sh
  source "$ROOT/scripts/onnxruntime_node.sh"
  if ! ort_node_setup compare.sh; then
    log "skipping the ONNX Runtime rows"
    ORT=0
  elif ! "$BENCH_NN" --threads "$THREADS" --export-onnx "$OUT/onnx" --models "$MODELS" > "$OUT/onnx_export.jsonl"; then
    log "bench_nn could not export the models to ONNX; skipping the ONNX Runtime rows"
    ORT=0
  else
    log "ONNX Runtime rows: $ort_runtime, models in $OUT/onnx"
  fi
fi
ort_side() { node "$ROOT/bench/ort_infer.js" "$OUT/onnx/$1.json" --threads "$THREADS" "${@:2}"; }
for round in $(seq 1 "$ROUNDS"); do
  if [ "$LAYERS" = 1 ]; then
    log "round $round: layers"
    ours_side --no-gemm --layers --reps "$REPS" >> "$OUT/layers_ours.jsonl"
    torch_side --no-gemm --layers --reps "$REPS" >> "$OUT/layers_torch.jsonl"
  fi
  for model in ${MODELS//,/ }; do
    log "round $round: $model"
    ours_side --no-gemm --models "$model" --reps "$REPS" >> "$OUT/models_ours.jsonl"
    torch_side --no-gemm --models "$model" --reps "$REPS" >> "$OUT/models_torch.jsonl"
    if [ "$BF16" = 1 ]; then
      ours_side --no-gemm --models "$model" --reps "$REPS" --precision bf16 >> "$OUT/models_ours_bf16.jsonl"
      torch_side --no-gemm --models "$model" --reps "$REPS" --autocast bf16 >> "$OUT/models_torch_bf16.jsonl"
    fi
    if [ "$ORT" != 0 ]; then
      for batch in 1 4; do
        ours_side --no-gemm --models "$model" --passes infer --batch "$batch" --reps "$REPS" >> "$OUT/infer_ours.jsonl"
        ort_side "$model" --batch "$batch" --reps "$REPS" >> "$OUT/infer_ort.jsonl"
      done
    fi
  done
done
fi

"$PYTHON" - "$OUT" <<'PY'
import glob, json, os, statistics, sys
out = sys.argv[1]
def load(pattern):
    rows = []
    for path in sorted(glob.glob(os.path.join(out, pattern))):
        rows += [json.loads(line) for line in open(path) if line.startswith("{")]
    return rows
def by_key(rows):
    groups = {}
    for r in rows:
        groups.setdefault((r["name"], r["pass"]), []).append(r)
    return groups
gemm_ours = load("gemm_ours.jsonl")
peak_ours = [r for r in gemm_ours if r["kind"] == "gemm"][0]["gflops"]
peak_torch = load("gemm_torch.jsonl")[0]["gflops"]
gemm_peak = max(peak_ours, peak_torch)
print(f"GEMM rate (sgemm 2048^2): ours (Eigen) {peak_ours:.1f} GFLOP/s, PyTorch (OpenBLAS) {peak_torch:.1f} GFLOP/s (information)")
# The machine's fp32 limit: the vfmadd231ps loop on every thread. Where bench_nn has none (a build
# without AVX2 + FMA) the shares fall back to the faster of the two sgemm rates.
fma = [r for r in gemm_ours if r["kind"] == "fma_peak"]
if fma:
    peak = fma[0]["gflops"]
    print(f"fp32 FMA peak (vfmadd231ps, {fma[0]['width']}, {fma[0]['chains']} chains x {fma[0]['threads']} threads): {peak:.1f} GFLOP/s; every fp32 share is of it")
else:
    peak = gemm_peak
    print(f"no fp32 FMA peak (this bench_nn has no AVX2 + FMA loop); fp32 shares are of the higher sgemm rate, {peak:.1f}")
def table(kind_rows_ours, kind_rows_torch, title, peak=peak):
    ours, torch = by_key(kind_rows_ours), by_key(kind_rows_torch)
    print(f"\n{title}")
    print(f"{'name':30s} {'pass':9s} {'ours s':>9s} {'torch s':>9s} {'ratio':>6s} {'ours GF/s':>9s} {'share':>6s} {'torch GF/s':>10s} {'share':>6s}")
    ratios = {}
    for key in ours:
        if key not in torch:
            continue
        o = statistics.median(r["seconds"] for r in ours[key])
        t = statistics.median(r["seconds"] for r in torch[key])
        gflop = ours[key][0]["gflop"]
        og, tg = (gflop / o if o else 0), (gflop / t if t else 0)
        ratios[key] = t / o
        print(f"{key[0]:30s} {key[1]:9s} {o:9.4f} {t:9.4f} {t / o:6.2f} {og:9.1f} {og / peak:6.2f} {tg:10.1f} {tg / peak:6.2f}")
    return ratios, ours, torch
layer_ours = [r for r in load("layers_ours.jsonl") if ":" not in r["pass"]]
if layer_ours:
    table(layer_ours, load("layers_torch.jsonl"), "Per layer (batch 4), median over rounds")
ratios, ours, torch = table(load("models_ours.jsonl"), load("models_torch.jsonl"),
                            "Whole models (batch 4, 128x416), median over rounds")
def rss(groups, name):
    rows = [r for (n, p), rs in groups.items() if n == name for r in rs]
    return round(statistics.median(r["peak_rss_mb"] for r in rows), 1) if rows else None
names = ["early16", "early32", "early64", "late32", "cross32"]
summary = {
    "train_ratio": {n: round(ratios[(n, "train")], 3) for n in names if (n, "train") in ratios},
    "infer_ratio": {n: round(ratios[(n, "infer")], 3) for n in names if (n, "infer") in ratios},
    "peak_rss_mb": {"ours_early64": rss(ours, "early64"), "torch_early64": rss(torch, "early64")},
    "gemm_peak_gflops": round(gemm_peak, 1),
    "fma_peak_gflops": round(fma[0]["gflops"], 1) if fma else None,
}
infer_ort = load("infer_ort.jsonl")
if infer_ort:
    def by_batch(rows):
        groups = {}
        for r in rows:
            groups.setdefault((r["name"], r["batch"]), []).append(r)
        return groups
    ours_b, ort_b = by_batch(load("infer_ours.jsonl")), by_batch(infer_ort)
    print(f"\nours vs ONNX Runtime ({infer_ort[0]['runtime']}, CPU, {infer_ort[0]['threads']} threads), fp32 inference at 128x416, median over rounds; ratio = ONNX Runtime time / ours")
    print(f"{'name':30s} {'batch':>5s} {'ours s':>9s} {'ort s':>9s} {'ratio':>6s} {'ours GF/s':>9s} {'share':>6s} {'ort GF/s':>10s} {'share':>6s}")
    ort_ratios = {}
    for key in sorted(ours_b, key=lambda k: (names.index(k[0]) if k[0] in names else len(names), k[0], k[1])):
        if key not in ort_b:
            continue
        o = statistics.median(r["seconds"] for r in ours_b[key])
        t = statistics.median(r["seconds"] for r in ort_b[key])
        gflop = ours_b[key][0]["gflop"]
        og, tg = gflop / o, gflop / t
        ort_ratios.setdefault(key[0], {})[f"b{key[1]}"] = round(t / o, 3)
        print(f"{key[0]:30s} {key[1]:5d} {o:9.4f} {t:9.4f} {t / o:6.2f} {og:9.1f} {og / peak:6.2f} {tg:10.1f} {tg / peak:6.2f}")
    summary["infer_ratio_ort"] = ort_ratios
    summary["ort_runtime"] = infer_ort[0]["runtime"]
bf16_ours = load("models_ours_bf16.jsonl")
if bf16_ours:
    dp = [r for r in load("dpbf16_ours.jsonl") if r["kind"] == "dpbf16_peak"]
    dp_peak = dp[0]["gflops"] if dp else 0.0
    print(f"\nbf16 dot-product peak (vdpbf16ps, {dp[0]['threads'] if dp else '?'} threads): {dp_peak:.1f} GFLOP/s; the bf16 table's shares are of it")
    ratios16, ours16, _ = table(bf16_ours, load("models_torch_bf16.jsonl"),
                               "Whole models in bf16 (ours --precision bf16, PyTorch bf16 autocast)",
                               peak=dp_peak or peak)
    summary["train_ratio_bf16"] = {n: round(ratios16[(n, "train")], 3) for n in names if (n, "train") in ratios16}
    summary["infer_ratio_bf16"] = {n: round(ratios16[(n, "infer")], 3) for n in names if (n, "infer") in ratios16}
    def med(groups, key):
        return statistics.median(r["seconds"] for r in groups[key])
    # Our fp32 time over our bf16 time: > 1 means bf16 is faster.
    summary["ours_bf16_vs_fp32"] = {p: {n: round(med(ours, (n, p)) / med(ours16, (n, p)), 3)
                                        for n in names if (n, p) in ours and (n, p) in ours16}
                                    for p in ("train", "infer")}
    summary["dpbf16_peak_gflops"] = round(dp_peak, 1)
print(f"\npeak RSS of the early64 process (its training step): ours {summary['peak_rss_mb']['ours_early64']} MB, PyTorch {summary['peak_rss_mb']['torch_early64']} MB")
print(json.dumps(summary, separators=(", ", ": ")))
PY
