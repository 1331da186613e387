#!/usr/bin/env python3
"""Projects the wall time of the thesis grid (configs/thesis/grid.json: 15 models x 5 folds) on N
units, cells only and cells + data parallelism, from one measured step time. docs/SCALING.md
explains the model and prints its output.

    python3 bench/scale_projection.py --roadfuse build/roadfuse --step-s 3.4 [--gbps 1.17]

A unit is one rank with the cores the step time was measured on (here: 2 cores). Per model:
MACs and parameters from `roadfuse summary` of its thesis config. A cell (one fold) is
epochs x steps_per_epoch training steps plus validation; its step time scales with MACs from the
measured early-fusion base-64 step. Data parallelism on k ranks: each computes batch/k images
and the gradients go through a ring allreduce of P x 4 bytes,
    t_step(k) = t_step(1) / k + 2 (k - 1) / k * 4 P / bandwidth + 2 (k - 1) * latency,
with k <= batch (one image per rank at least). Cells are scheduled longest first on the least
loaded unit (what rank 0 does). Cells + data parallelism: the shortest wall time W such that
the cells fit on N units when every cell either shares units with others (packed first fit,
longest first, when it ends by W on one unit) or gets the fewest of 2, 4, ... ranks that end it
by W (run as a job of its own, docs/SCALING.md).
"""
import argparse
import heapq
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GRID = ["single_rgb", "single_adi", "single_alt"] + [
    f"{t}_{i}" for t in ("early", "late", "cross")
    for i in ("rgb_adi", "rgb_alt", "adi_alt", "rgb_adi_alt")]


def model_costs(roadfuse):
    costs = {}
    for name in GRID:
        out = subprocess.run([roadfuse, "--threads", "1", "summary", str(ROOT / "configs/thesis" / f"{name}.json")],
                             check=True, capture_output=True, text=True).stdout
        m = re.search(r"total: ([\d,]+) parameters, [\d.]+ GMAC \(([\d,]+) MACs\)", out)
        costs[name] = (int(m.group(1).replace(",", "")), int(m.group(2).replace(",", "")))
    return costs


def lpt(durations, units):
    """Longest first on the least loaded unit: the makespan."""
    loads = [0.0] * units
    heapq.heapify(loads)
    for d in sorted(durations, reverse=True):
        heapq.heappush(loads, heapq.heappop(loads) + d)
    return max(loads)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--roadfuse", default=str(ROOT / "build/roadfuse"))
    ap.add_argument("--step-s", type=float, required=True,
                    help="measured seconds of one training step of early_rgb_adi base 64, batch 4, 128x416, on one unit")
    ap.add_argument("--gbps", type=float, default=1.17, help="allreduce link bandwidth, GB/s (10 GbE: ~1.17)")
    ap.add_argument("--latency-us", type=float, default=50.0)
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--steps", type=int, default=400, help="steps per epoch: 160 frames x 10 copies / batch 4")
    ap.add_argument("--val-share", type=float, default=0.08,
                    help="validation per epoch as a share of training (400 images forward-only, ~1/3 of a step each)")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--units", default="1,8,32,75,150")
    args = ap.parse_args()

    costs = model_costs(args.roadfuse)
    ref_macs = costs["early_rgb_adi"][1]
    cells = []  # (name, params, step seconds on one unit)
    for name in GRID:
        params, macs = costs[name]
        for _ in range(5):
            cells.append((name, params, args.step_s * macs / ref_macs))

    def cell_hours(params, step1, k):
        comm = 2 * (k - 1) / k * 4 * params / (args.gbps * 1e9) + 2 * (k - 1) * args.latency_us * 1e-6
        step = step1 / k + comm
        # validation runs on rank 0 alone (train/core/trainer.cpp), at the one-unit speed
        return (args.epochs * args.steps * (step + args.val_share * step1)) / 3600.0

    total = sum(cell_hours(p, s, 1) for _, p, s in cells)
    print(f"# {len(cells)} cells, {total:,.0f} unit-hours in all; longest cell "
          f"{max(cell_hours(p, s, 1) for _, p, s in cells):.1f} h")
    for name in ("early_rgb_adi", "late_rgb_adi", "late_rgb_adi_alt"):
        p, s = costs[name][0], args.step_s * costs[name][1] / ref_macs
        row = [f"k={k}: {s / k + 2 * (k - 1) / k * 4 * p / (args.gbps * 1e9):.2f} s" for k in (1, 2, 4)]
        print(f"# step of {name} ({4 * p / 1e6:.0f} MB of gradients): " + ", ".join(row))
    print("| units | cells only (h) | cells + data parallel (h) | ranks per cell |")
    print("|---:|---:|---:|---|")
    for n in (int(u) for u in args.units.split(",")):
        only = lpt([cell_hours(p, s, 1) for _, p, s in cells], n)
        # Cells + data parallelism: the shortest wall time W for which the cells fit on n units,
        # each cell either packed with others on shared units (first fit, longest first, if it
        # takes <= W on one unit) or given the fewest k in 1, 2, 4, ... ranks that end it by W.
        def units_needed(wall):
            bins, dedicated, ranks = [], 0, []
            for _, p, s in sorted(cells, key=lambda c: -c[2]):
                t1 = cell_hours(p, s, 1)
                if t1 <= wall:
                    for b in range(len(bins)):
                        if bins[b] + t1 <= wall:
                            bins[b] += t1
                            break
                    else:
                        bins.append(t1)
                    ranks.append(1)
                    continue
                k = 2
                while k <= args.batch and cell_hours(p, s, k) > wall:
                    k *= 2
                if k > args.batch:
                    return None, None
                dedicated += k
                ranks.append(k)
            return len(bins) + dedicated, ranks
        lo, hi = 0.0, only
        for _ in range(60):
            mid = (lo + hi) / 2
            need, _ = units_needed(mid)
            if need is not None and need <= n:
                hi = mid
            else:
                lo = mid
        _, ranks = units_needed(hi)
        mix = ", ".join(f"{c} cells x {r}" for r, c in sorted({r: ranks.count(r) for r in ranks}.items()))
        print(f"| {n} | {only:,.1f} | {hi:,.1f} | {mix} |")


if __name__ == "__main__":
    main()
