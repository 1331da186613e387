#!/usr/bin/python3
"""Makes the PyTorch-golden fixtures under tests/data/torch/ (tests/test_train_torch_golden.cpp).

    scripts/make_torch_fixtures.sh            # installs python3-torch, builds roadfuse, runs this
    /usr/bin/python3 scripts/make_torch_fixtures.py --roadfuse build/roadfuse [--out tests/data/torch]

For each case (a topology, with and without batch norm; cross_add_siamese is cross_add with
model.share_weights) a tiny model (depth 2, base 2, a batch
of 2 at 14x38, which the model pads to 16x40) is built in PyTorch with roadfuse's parameter names
(scripts/roadfuse_torch.py) and initialised from roadfuse's own initial checkpoint
(`roadfuse init`), so both start equal. From those weights, in training mode, PyTorch records:

    input [2, C, 14, 38], target [2, 1, 14, 38]   fixed pseudo-random data (seeded, see INPUT_SCALE)
    init                                          the initial state (roadfuse's weights)
    logits                                        the forward from init
    loss [2]                                      BCE with logits (mean) and soft Dice (smooth 1)
    grad_bce, grad_dice                           d loss / d parameters, each from init
    <opt>.step1, <opt>.step3                      the state after 1 and 3 steps from init of
                                                  loss = BCE + Dice on the same batch
    <opt>.losses [3]                              the loss of each of those steps
    eval_logits (batch norm only)                 the eval-mode forward after adam's 3 steps
                                                  (running statistics)

Also written/ (make_torch_written): a checkpoint PyTorch wrote, for roadfuse to load.

opt is adam for every case, and also adamw and sgd with momentum for "single" and "single_bn"
(the update rules do not depend on the topology; this keeps each file below ~120 KB).
A state is the state_dict (parameters and buffers) packed into one float32 vector in the order
of the metadata "state_names", each tensor flattened row-major with the shape of the model's
tensor; gradients are packed the same way in the order of "param_names". The metadata also
holds the resolved config ("config"), the optimizers' hyperparameters ("optimizers", roadfuse's
train.* names) and the torch version. num_batches_tracked is stored as a float (exact).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import roadfuse_torch as rt  # noqa: E402

BATCH, HEIGHT, WIDTH = 2, 14, 38
# Inputs are U(-INPUT_SCALE, INPUT_SCALE). roadfuse's initialisation (PyTorch's default,
# kaiming_uniform with a = sqrt(5)) shrinks a plain ReLU U-Net's signal ~2.4x per conv, so at unit
# scale the deep layers of these tiny models without batch norm are bias-dominated, many ReLUs
# dead and the early and attention models' gradients all zero: nothing would be compared there.
# At this scale every layer carries signal (a few % of the gradients are exactly zero).
INPUT_SCALE = 100.0

# name -> (topology, inputs, extra model keys)
CASES = {
    "single": ("single", ["rgb"], {"padding": "replicate"}),
    "early": ("early", ["rgb", "adi"], {"padding": "reflect"}),
    "late": ("late", ["rgb", "adi"], {"padding": "zeros"}),
    "cross": ("cross", ["rgb", "adi"], {"padding": "replicate"}),
    "cross_add": ("cross_add", ["rgb", "adi"], {"padding": "replicate"}),
    "cross3": ("cross", ["rgb", "adi", "alt"], {"padding": "replicate", "skip_routing": [2, 0, 1]}),
    "attention": ("attention", ["rgb", "adi"], {"padding": "replicate"}),
    # Siamese streams: one shared U-Net, rgb and adi stems (appended: the cases above keep
    # their seeds).
    "cross_add_siamese": ("cross_add", ["rgb", "adi"],
                          {"padding": "replicate", "share_weights": True}),
}

# roadfuse's train.* names; the torch optimizer each is.
OPTIMIZERS = {
    "adam": {"optimizer": "adam", "lr": 0.01, "betas": [0.9, 0.999], "eps": 1e-3,
             "weight_decay": 0.001},
    "adamw": {"optimizer": "adamw", "lr": 0.01, "betas": [0.9, 0.999], "eps": 1e-3,
              "weight_decay": 0.1},
    "sgd": {"optimizer": "sgd", "lr": 0.1, "momentum": 0.9, "nesterov": False,
            "weight_decay": 0.001},
}
STEPS = 3


def torch_optimizer(settings, params):
    kind = settings["optimizer"]
    if kind == "adam":
        return torch.optim.Adam(params, lr=settings["lr"], betas=tuple(settings["betas"]),
                                eps=settings["eps"], weight_decay=settings["weight_decay"],
                                foreach=False)
    if kind == "adamw":
        return torch.optim.AdamW(params, lr=settings["lr"], betas=tuple(settings["betas"]),
                                 eps=settings["eps"], weight_decay=settings["weight_decay"],
                                 foreach=False)
    return torch.optim.SGD(params, lr=settings["lr"], momentum=settings["momentum"],
                           nesterov=settings["nesterov"], weight_decay=settings["weight_decay"],
                           foreach=False)


def bce(logits, target):
    return F.binary_cross_entropy_with_logits(logits, target)


def dice(logits, target, smooth=1.0):
    p = torch.sigmoid(logits)
    return 1 - (2 * (p * target).sum() + smooth) / (p.sum() + target.sum() + smooth)


def config_for(topology, inputs, extra, batch_norm):
    model = {"topology": topology, "depth": 2, "base": 2, "batch_norm": batch_norm,
             "dropout": 0, "padding": "replicate"}
    model.update(extra)
    return {"data": {"inputs": inputs, "height": HEIGHT, "width": WIDTH},
            "model": model, "train": {"seed": 7}}


def roadfuse_init(roadfuse, config, folder):
    """roadfuse's initial checkpoint of `config`: (state arrays, resolved config)."""
    cfg = os.path.join(folder, "config.json")
    out = os.path.join(folder, "init.safetensors")
    with open(cfg, "w") as f:
        json.dump(config, f)
    subprocess.run([roadfuse, "init", cfg, "--out", out], check=True, stdout=subprocess.DEVNULL)
    arrays, metadata = rt.read_safetensors(out)
    return arrays, json.loads(metadata["config"])


def packed(tensors, names):
    return torch.cat([tensors[n].detach().to(torch.float32).reshape(-1) for n in names]).clone()


def snapshot(model, state_names):
    return packed(model.state_dict(), state_names)


def make_case(name, topology, inputs, extra, batch_norm, roadfuse, seed, optimizers):
    config = config_for(topology, inputs, extra, batch_norm)
    with tempfile.TemporaryDirectory() as folder:
        init_arrays, resolved = roadfuse_init(roadfuse, config, folder)
    model = rt.build(resolved)
    init_state = rt._state_from_arrays(model, init_arrays, f"{name} init")
    channels = model.in_channels
    g = torch.Generator().manual_seed(seed)
    x = (torch.rand(BATCH, channels, HEIGHT, WIDTH, generator=g) * 2 - 1) * INPUT_SCALE
    # A road-like target: the lower part of the image, with a ragged boundary.
    rows = torch.arange(HEIGHT).view(1, 1, HEIGHT, 1).float()
    edge = HEIGHT * 0.45 + 3 * torch.rand(BATCH, 1, 1, WIDTH, generator=g)
    target = (rows >= edge).float()

    state_names = list(model.state_dict().keys())
    param_names = [n for n, _ in model.named_parameters()]
    record = {"input": x, "target": target, "init": packed(init_state, state_names)}

    def reset():
        model.load_state_dict(init_state, strict=True)
        model.train()

    # Forward, losses, gradients of each loss from the initial weights.
    losses = []
    for loss_name, loss_fn in (("bce", bce), ("dice", dice)):
        reset()
        model.zero_grad(set_to_none=True)
        logits = model(x)
        loss = loss_fn(logits, target)
        loss.backward()
        if loss_name == "bce":
            record["logits"] = logits.detach().clone()
        losses.append(float(loss))
        record[f"grad_{loss_name}"] = packed({n: p.grad for n, p in model.named_parameters()},
                                             param_names)
    record["loss"] = torch.tensor(losses, dtype=torch.float32)

    for opt_name in optimizers:
        settings = OPTIMIZERS[opt_name]
        reset()
        opt = torch_optimizer(settings, model.parameters())
        losses = []
        for step in range(1, STEPS + 1):
            opt.zero_grad(set_to_none=True)
            logits = model(x)
            loss = bce(logits, target) + dice(logits, target)
            losses.append(float(loss))
            loss.backward()
            opt.step()
            if step in (1, STEPS):
                record[f"{opt_name}.step{step}"] = snapshot(model, state_names)
        record[f"{opt_name}.losses"] = torch.tensor(losses, dtype=torch.float32)
        if batch_norm and opt_name == "adam":
            model.eval()
            with torch.no_grad():
                record["eval_logits"] = model(x).clone()

    metadata = {
        "config": json.dumps(resolved, separators=(",", ":")),
        "optimizers": json.dumps({k: OPTIMIZERS[k] for k in optimizers}, separators=(",", ":")),
        "state_names": json.dumps(state_names),
        "param_names": json.dumps(param_names),
        "steps": str(STEPS),
        "made_by": f"scripts/make_torch_fixtures.py, torch {torch.__version__}",
    }
    return record, metadata


def make_torch_written(roadfuse, out):
    """tests/data/torch/written/: a checkpoint written by PyTorch (roadfuse_torch.save) of a model
    PyTorch initialised and trained 2 Adam steps (so BN running stats and num_batches_tracked = 2,
    int64, are PyTorch's), with its optimizer file, and expected.safetensors: an input and
    PyTorch's eval-mode logits for it."""
    config = config_for("cross", ["rgb", "adi"], {"padding": "replicate"}, True)
    with tempfile.TemporaryDirectory() as folder:
        _, resolved = roadfuse_init(roadfuse, config, folder)
    torch.manual_seed(11)
    model = rt.build(resolved)
    g = torch.Generator().manual_seed(12)
    x = (torch.rand(BATCH, model.in_channels, HEIGHT, WIDTH, generator=g) * 2 - 1) * INPUT_SCALE
    target = (torch.rand(BATCH, 1, HEIGHT, WIDTH, generator=g) > 0.5).float()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, foreach=False)
    model.train()
    for _ in range(2):
        opt.zero_grad(set_to_none=True)
        bce(model(x), target).backward()
        opt.step()
    folder = os.path.join(out, "written")
    os.makedirs(folder, exist_ok=True)
    for f in os.listdir(folder):
        os.unlink(os.path.join(folder, f))
    state = {"step_in_epoch": 0, "best_val_maxf": -1, "best_epoch": -1, "stale_epochs": 0,
             "finished": False, "fold": -1}
    rt.save(model, resolved, os.path.join(folder, "last.safetensors"), optimizer=opt, epoch=1,
            step=2, trainer_state=state)
    model.eval()
    with torch.no_grad():
        logits = model(x)
    rt.write_safetensors(os.path.join(folder, "expected.safetensors"),
                         {"input": x, "eval_logits": logits},
                         {"made_by": f"scripts/make_torch_fixtures.py, torch {torch.__version__}"})
    print(f"{folder}: {', '.join(sorted(os.listdir(folder)))}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--roadfuse", default="build/roadfuse")
    parser.add_argument("--out", default="tests/data/torch")
    parser.add_argument("--only", default="", help="comma-separated case names")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    os.makedirs(args.out, exist_ok=True)
    only = set(filter(None, args.only.split(",")))
    if not only or "written" in only:
        make_torch_written(args.roadfuse, args.out)
    for i, (name, (topology, inputs, extra)) in enumerate(CASES.items()):
        for batch_norm in (False, True):
            case = name + ("_bn" if batch_norm else "")
            if only and case not in only and name not in only:
                continue
            optimizers = list(OPTIMIZERS) if name == "single" else ["adam"]
            record, metadata = make_case(case, topology, inputs, extra, batch_norm, args.roadfuse,
                                         1000 + 2 * i + batch_norm, optimizers)
            path = os.path.join(args.out, f"{case}.safetensors")
            rt.write_safetensors(path, record, metadata)
            print(f"{path}: {len(record)} tensors, {os.path.getsize(path) // 1024} KB, "
                  f"bce {float(record['loss'][0]):.6f} dice {float(record['loss'][1]):.6f}")


if __name__ == "__main__":
    main()
