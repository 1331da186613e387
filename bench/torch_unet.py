#!/usr/bin/env python3
"""The bench_nn models and layers in PyTorch, printing bench_nn's JSON-lines schema.

    python3 bench/torch_unet.py [--threads T] [--reps R] [--layers] [--models early16,...]
                                [--passes train,infer] [--bases 16,32,64] [--no-gemm]
                                [--autocast bf16]

Same U-Net as bench/bench_nn.cpp (and fusion/unet.h): enc.0..3 (two 3x3 conv + ReLU, then a
2x2 max-pool), bottleneck, dec.0..3 (2x2 stride-2 transposed conv, concat with the skip, two
3x3 conv + ReLU), widths base * 2^level, a 1x1 head over the concatenated last decoder maps.
early = one stream over 4 channels; late = RGB and 1-channel streams with their own skips;
cross = the decoder of stream i takes the skips of stream (i + 1) mod 2. Batch 4, 128x416.
FLOPs count convolutions only (2 * MACs); a training step counts 3x the forward.
--autocast bf16 runs the models' forward under torch.autocast("cpu", dtype=torch.bfloat16) (the
loss on the fp32 logits), PyTorch's bf16 mixed precision, the counterpart of bench_nn --precision
bf16.
"""
import contextlib
import argparse
import json
import resource
import statistics
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

BATCH, HEIGHT, WIDTH, DEPTH = 4, 128, 416, 4
GEMM_PEAK = 0.0
AUTOCAST = None  # --autocast bf16: torch.bfloat16


def autocast():
    if AUTOCAST is None:
        return contextlib.nullcontext()
    return torch.autocast("cpu", dtype=AUTOCAST)


def emit(kind, name, pass_, seconds, gflop, **extra):
    gflops = gflop / seconds if seconds > 0 else 0.0
    record = {"side": "torch", "kind": kind, "name": name, "pass": pass_,
              "seconds": round(seconds, 6), "images_per_s": round(BATCH / seconds, 3),
              "gflop": round(gflop, 4), "gflops": round(gflops, 2),
              "peak_share": round(gflops / GEMM_PEAK, 4) if GEMM_PEAK > 0 else 0.0,
              "precision": "bf16" if AUTOCAST is not None else "fp32"}
    record.update(extra)
    print(json.dumps(record, separators=(",", ":")), flush=True)


def time_median(reps, body, warmup=True):
    if warmup:
        body()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        body()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure_gemm_peak():
    n = 2048
    a, b = torch.rand(n, n), torch.rand(n, n)
    c = torch.mm(a, b)
    best = 1e30
    for _ in range(5):
        t0 = time.perf_counter()
        c = torch.mm(a, b)
        best = min(best, time.perf_counter() - t0)
    gflop = 2.0 * n ** 3 * 1e-9
    print(json.dumps({"side": "torch", "kind": "gemm", "name": "sgemm2048", "pass": "forward",
                      "seconds": round(best, 6), "gflop": round(gflop, 4),
                      "gflops": round(gflop / best, 2), "threads": torch.get_num_threads(),
                      "checksum": round(float(c[0, 0]), 3)}, separators=(",", ":")), flush=True)
    return gflop / best


# --- per layer ---

def bench_conv3x3(c, o, level, reps):
    h, w = HEIGHT >> level, WIDTH >> level
    x, wt, b = torch.rand(BATCH, c, h, w) * 2 - 1, torch.rand(o, c, 3, 3) * 2 - 1, torch.rand(o)
    dy = torch.rand(BATCH, o, h, w) * 2 - 1
    gflop = 2.0 * BATCH * o * h * w * c * 9 * 1e-9
    name = f"conv3x3_c{c}_o{o}_{h}x{w}"
    with torch.no_grad():
        emit("layer", name, "forward",
             time_median(reps, lambda: F.conv2d(x, wt, b, padding=1)), gflop)
        emit("layer", name, "backward", time_median(reps, lambda: torch.ops.aten.convolution_backward(
            dy, x, wt, [o], [1, 1], [1, 1], [1, 1], False, [0, 0], 1, [True, True, True])),
            2 * gflop)


def bench_up2x2(c, o, level, reps):
    h, w = HEIGHT >> (level + 1), WIDTH >> (level + 1)
    x, wt, b = torch.rand(BATCH, c, h, w) * 2 - 1, torch.rand(c, o, 2, 2) * 2 - 1, torch.rand(o)
    dy = torch.rand(BATCH, o, 2 * h, 2 * w) * 2 - 1
    gflop = 2.0 * BATCH * c * h * w * o * 4 * 1e-9
    name = f"upconv2x2_c{c}_o{o}_{h}x{w}"
    with torch.no_grad():
        emit("layer", name, "forward",
             time_median(reps, lambda: F.conv_transpose2d(x, wt, b, stride=2)), gflop)
        emit("layer", name, "backward", time_median(reps, lambda: torch.ops.aten.convolution_backward(
            dy, x, wt, [o], [2, 2], [0, 0], [1, 1], True, [0, 0], 1, [True, True, True])),
            2 * gflop)


def bench_maxpool(c, level, reps):
    h, w = HEIGHT >> level, WIDTH >> level
    x = (torch.rand(BATCH, c, h, w) * 2 - 1).requires_grad_()
    name = f"maxpool2x2_c{c}_{h}x{w}"
    with torch.no_grad():
        emit("layer", name, "forward", time_median(reps, lambda: F.max_pool2d(x, 2)), 0.0)

    def train():
        x.grad = None
        F.max_pool2d(x, 2).sum().backward()
    emit("layer", name, "train", time_median(reps, train), 0.0)


def bench_layers(bases, reps):
    for base in bases:
        for level in range(DEPTH + 1):
            width = base << level
            if level == 0:
                for first_in in (4, 3, 1):  # early fusion; the RGB and LiDAR streams
                    bench_conv3x3(first_in, width, level, reps)
            else:
                bench_conv3x3(width // 2, width, level, reps)
            bench_conv3x3(width, width, level, reps)
            if level < DEPTH:
                bench_conv3x3(2 * width, width, level, reps)
                bench_up2x2(2 * width, width, level, reps)
                bench_maxpool(width, level, reps)


# --- whole models ---

class Block(nn.Module):
    def __init__(self, cin, cout, upsample_from=0):
        super().__init__()
        self.up = nn.ConvTranspose2d(upsample_from, cout, 2, stride=2) if upsample_from else None
        self.conv1 = nn.Conv2d(cin, cout, 3, padding=1)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)

    def forward(self, x):
        return F.relu(self.conv2(F.relu(self.conv1(x), inplace=True)), inplace=True)


class Stream(nn.Module):
    def __init__(self, cin, base):
        super().__init__()
        self.enc = nn.ModuleList()
        for level in range(DEPTH):
            self.enc.append(Block(cin, base << level))
            cin = base << level
        self.bottleneck = Block(cin, base << DEPTH)
        self.dec = nn.ModuleList(Block(2 * (base << level), base << level, 2 * (base << level))
                                 for level in reversed(range(DEPTH)))

    def encode(self, x):
        skips = []
        for block in self.enc:
            x = block(x)
            skips.append(x)
            x = F.max_pool2d(x, 2)
        return skips, self.bottleneck(x)

    def decode(self, x, skips):
        for i, block in enumerate(self.dec):
            x = block(torch.cat([block.up(x), skips[-1 - i]], 1))
        return x


class Model(nn.Module):
    def __init__(self, name):
        super().__init__()
        self.topology = name.rstrip("0123456789")
        base = int(name[len(self.topology):])
        if self.topology == "early":
            self.slices = [(0, 4)]
        elif self.topology in ("late", "cross"):
            self.slices = [(0, 3), (3, 4)]
        else:
            raise SystemExit(f"torch_unet.py: --models: unknown model '{name}'")
        self.streams = nn.ModuleList(Stream(e - b, base) for b, e in self.slices)
        self.head = nn.Conv2d(base * len(self.slices), 1, 1)

    def forward(self, x):
        n = len(self.streams)
        encoded = [s.encode(x if n == 1 else x[:, b:e]) for s, (b, e) in zip(self.streams, self.slices)]
        outs = []
        for i, s in enumerate(self.streams):
            source = (i + 1) % n if self.topology == "cross" else i
            outs.append(s.decode(encoded[i][1], encoded[source][0]))
        return self.head(outs[0] if n == 1 else torch.cat(outs, 1))


def forward_gflop(model):
    """Conv FLOPs of one forward pass at batch 4, 128x416 (from module shapes)."""
    total = 0.0
    for stream in model.streams:
        for level, block in enumerate(list(stream.enc) + [stream.bottleneck]):
            pixels = (HEIGHT >> level) * (WIDTH >> level)
            for conv in (block.conv1, block.conv2):
                total += 2.0 * conv.in_channels * conv.out_channels * 9 * pixels
        for i, block in enumerate(stream.dec):
            level = DEPTH - 1 - i
            pixels = (HEIGHT >> level) * (WIDTH >> level)
            total += 2.0 * block.up.in_channels * block.up.out_channels * 4 * pixels / 4
            for conv in (block.conv1, block.conv2):
                total += 2.0 * conv.in_channels * conv.out_channels * 9 * pixels
    total += 2.0 * model.head.in_channels * HEIGHT * WIDTH
    return total * BATCH * 1e-9


def bench_model(name, passes, reps):
    torch.manual_seed(0)
    model = Model(name)
    params = sum(p.numel() for p in model.parameters())
    x = torch.rand(BATCH, 4, HEIGHT, WIDTH)
    target = (torch.rand(BATCH, 1, HEIGHT, WIDTH) < 0.3).float()
    gflop = forward_gflop(model)
    for pass_ in passes:
        value = [0.0]
        if pass_ == "train":
            opt = torch.optim.Adam(model.parameters(), lr=1e-4)

            def step():
                opt.zero_grad(set_to_none=True)
                with autocast():
                    logits = model(x)
                loss = F.binary_cross_entropy_with_logits(logits.float(), target)
                loss.backward()
                opt.step()
                value[0] = loss.item()
            step()  # two warm-up steps, as bench_nn (whose buffer pool settles in two)
            step()
            seconds = time_median(reps, step, warmup=False)
        elif pass_ == "infer":
            def forward():
                with torch.no_grad(), autocast():
                    value[0] = float(model(x)[0, 0, 0, 0])
            forward()
            seconds = time_median(reps, forward, warmup=False)
        else:
            raise SystemExit(f"torch_unet.py: --passes: unknown pass '{pass_}'")
        emit("model", name, pass_, seconds, 3 * gflop if pass_ == "train" else gflop,
             params=params, peak_rss_mb=round(peak_rss_mb(), 1), value=round(value[0], 6))


def main():
    global GEMM_PEAK
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=0, help="0 = all cores")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--layers", action="store_true")
    ap.add_argument("--no-gemm", action="store_true")
    ap.add_argument("--models", default="")
    ap.add_argument("--passes", default="train,infer")
    ap.add_argument("--bases", default="16,32,64")
    ap.add_argument("--autocast", choices=["bf16"], default=None)
    args = ap.parse_args()
    global AUTOCAST
    if args.autocast == "bf16":
        AUTOCAST = torch.bfloat16
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    if not args.no_gemm:
        GEMM_PEAK = measure_gemm_peak()
    if args.layers:
        bench_layers([int(b) for b in args.bases.split(",") if b], max(1, args.reps))
    passes = [p for p in args.passes.split(",") if p]
    for name in [m for m in args.models.split(",") if m]:
        bench_model(name, passes, max(1, args.reps))


if __name__ == "__main__":
    sys.exit(main())
