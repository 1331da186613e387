#!/usr/bin/python3
"""roadfuse checkpoint -> PyTorch -> roadfuse, checked end to end (scripts/torch_roundtrip.sh runs it).

    /usr/bin/python3 scripts/torch_roundtrip.py --roadfuse build/roadfuse --work DIR --kitti KITTI \
        --config CONFIG --set KEY=VALUE ...

DIR holds runs/two (trained 2 epochs) and runs/one (the same config, 1 epoch), both by roadfuse.
Checks, each printing what it measured and exiting 1 on a failure:
  1. probabilities: scripts/roadfuse_torch.load(runs/one/best) gives, on the inputs roadfuse
     feeds the network for a real KITTI frame (`predict --save-arrays`), roadfuse's probabilities
     to float32 rounding and the same 8-bit PNG bytes (at most 1 level apart);
  2. eval: the model saved back by roadfuse_torch.save is scored by `roadfuse eval` exactly as
     the original checkpoint;
  3. resume: runs/one/last and its Adam state, loaded into PyTorch (load, load_optimizer) and
     saved by PyTorch as an unfinished 2-epoch run, continue with `roadfuse train --resume` to
     the same final weights and test scores as runs/two, bit for bit;
  4. bad input: a PyTorch-written checkpoint with a missing, an extra or a mis-shaped tensor is
     refused by roadfuse (eval) and by roadfuse_torch.load, each naming the tensor.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import roadfuse_torch as rt  # noqa: E402

failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    if not ok:
        failures.append(what)


def run(cmd, expect_ok=True):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if expect_ok and r.returncode != 0:
        print(r.stdout)
        raise SystemExit(f"torch_roundtrip: {' '.join(cmd)} failed ({r.returncode})")
    return r


def scores(path):
    with open(path) as f:
        j = json.load(f)
    return {k: j[k] for k in ("perspective", "bev") if k in j} if "test" not in j else j["test"]


def byte(p):
    # eval::probability_to_byte: round to the nearest of 0..255.
    return np.floor(np.clip(p, 0.0, 1.0) * 255.0 + 0.5).astype(np.int64)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--roadfuse", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--kitti", required=True, help="a KITTI road layout with real training frames")
    ap.add_argument("--config", required=True)
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    bin_, work = args.roadfuse, args.work
    sets = [x for s in args.set for x in ("--set", s)]
    one, two = os.path.join(work, "runs/one"), os.path.join(work, "runs/two")

    # 1. Probabilities on a real frame.
    model = rt.load(os.path.join(one, "best.safetensors")).eval()
    pred = os.path.join(work, "pred")
    run([bin_, "--threads", "1", "predict", os.path.join(one, "best.safetensors"), "--kitti", args.kitti,
         "--split", "training", "--out", pred, "--save-arrays"])
    arrays = sorted(f for f in os.listdir(os.path.join(pred, "arrays")) if f.endswith("_input.npy"))
    check(len(arrays) > 0, f"predict --save-arrays wrote {len(arrays)} frame(s)")
    for name in arrays:
        frame = name[:-len("_input.npy")]
        x = torch.from_numpy(np.load(os.path.join(pred, "arrays", name)))
        ours = np.load(os.path.join(pred, "arrays", frame + "_probability.npy"))
        with torch.no_grad():
            theirs = torch.sigmoid(model(x))[0, 0].numpy()
        diff = float(np.abs(theirs - ours).max())
        levels = int(np.abs(byte(theirs) - byte(ours)).max())
        same = float(np.mean(byte(theirs) == byte(ours)))
        check(diff <= 1e-5 and levels <= 1,
              f"{frame} ({list(x.shape)}, {'+'.join(model.config['data']['inputs'])}): PyTorch vs "
              f"roadfuse probability max |diff| {diff:.2e}, 8-bit max {levels} level(s), "
              f"{100 * same:.3f} % of pixels the same byte")

    # 2. Saved by PyTorch, scored by roadfuse.
    copy = os.path.join(work, "torch_saved")
    os.makedirs(copy, exist_ok=True)
    saved = os.path.join(copy, "best.safetensors")
    state = json.loads(model.metadata.get("trainer_state", "null"))
    rt.save(model, rt.config_of(model), saved, epoch=int(model.metadata["epoch"]),
            step=int(model.metadata["step"]), trainer_state=state)
    a, _ = rt.read_safetensors(saved)
    nbt = [k for k in a if k.endswith("num_batches_tracked")]
    check(all(a[k].dtype == np.int64 for k in nbt),
          f"PyTorch-saved file: {len(a)} tensors, num_batches_tracked int64 ({len(nbt)} buffers)")
    run([bin_, "--threads", "1", "eval", os.path.join(one, "best.safetensors"), "--out",
         os.path.join(work, "eval_roadfuse")] + sets)
    run([bin_, "--threads", "1", "eval", saved, "--out", os.path.join(work, "eval_torch")] + sets)
    s_ours = scores(os.path.join(work, "eval_roadfuse/metrics.json"))
    s_theirs = scores(os.path.join(work, "eval_torch/metrics.json"))
    check(s_ours == s_theirs,
          f"roadfuse eval of the PyTorch-saved model: test MaxF "
          f"{100 * s_theirs['perspective']['all']['maxf']:.4f} % vs "
          f"{100 * s_ours['perspective']['all']['maxf']:.4f} % (all scores equal: {s_ours == s_theirs})")

    # 3. Resume in roadfuse from a PyTorch-written training checkpoint.
    last = os.path.join(one, "last.safetensors")
    m_last = rt.load(last)
    opt = rt.load_optimizer(last, m_last)
    config = json.loads(json.dumps(rt.config_of(m_last)))
    config["train"]["epochs"] = 2
    resumed = os.path.join(work, "runs/resumed")
    os.makedirs(resumed, exist_ok=True)
    st = json.loads(m_last.metadata["trainer_state"])
    st["finished"] = False
    epoch, step = int(m_last.metadata["epoch"]), int(m_last.metadata["step"])
    rt.save(m_last, config, os.path.join(resumed, "last.safetensors"), optimizer=opt, epoch=epoch,
            step=step, trainer_state=st)
    m_best = rt.load(os.path.join(one, "best.safetensors"))
    rt.save(m_best, config, os.path.join(resumed, "best.safetensors"),
            epoch=int(m_best.metadata["epoch"]), step=int(m_best.metadata["step"]),
            trainer_state=json.loads(m_best.metadata["trainer_state"]))
    if os.path.exists(os.path.join(one, "metrics.csv")):
        shutil.copy(os.path.join(one, "metrics.csv"), resumed)
    run([bin_, "--threads", "1", "train", args.config] + sets +
        ["--set", "train.epochs=2", "--out", resumed, "--resume"])
    w_two, _ = rt.read_safetensors(os.path.join(two, "last.safetensors"))
    w_res, _ = rt.read_safetensors(os.path.join(resumed, "last.safetensors"))
    worst = max(float(np.abs(w_two[k].astype(np.float64) - w_res[k].astype(np.float64)).max())
                for k in w_two)
    check(w_two.keys() == w_res.keys() and worst == 0.0,
          f"resumed from the PyTorch-written epoch-1 checkpoint: final weights vs the 2-epoch run "
          f"max |diff| {worst:g} over {len(w_two)} tensors")
    s_two, s_res = scores(os.path.join(two, "metrics.json")), scores(os.path.join(resumed, "metrics.json"))
    check(s_two == s_res, f"resumed run's test MaxF {100 * s_res['perspective']['all']['maxf']:.4f} % vs "
                          f"{100 * s_two['perspective']['all']['maxf']:.4f} % (all scores equal: {s_two == s_res})")

    # 4. Missing, extra and mis-shaped tensors in a PyTorch-written file.
    arrays, meta = rt.read_safetensors(saved)
    victim = sorted(k for k in arrays if k.endswith("conv1.weight"))[0]
    bad = {
        "missing": ({k: v for k, v in arrays.items() if k != victim}, victim),
        "extra": (dict(arrays, **{"streams.extra.weight": np.zeros(3, np.float32)}), "streams.extra.weight"),
        "misshaped": (dict(arrays, **{victim: np.zeros((1,) + arrays[victim].shape[1:], np.float32)}), victim),
    }
    for what, (tensors, name) in bad.items():
        path = os.path.join(copy, f"{what}.safetensors")
        rt.write_safetensors(path, tensors, meta)
        r = run([bin_, "--threads", "1", "eval", path, "--out", os.path.join(work, "eval_" + what)] + sets,
                expect_ok=False)
        msg = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else ""
        check(r.returncode != 0 and name in msg, f"roadfuse eval, {what} tensor: exit {r.returncode}, '{msg}'")
        try:
            rt.load(path)
            check(False, f"roadfuse_torch.load accepted a {what} tensor")
        except rt.CheckpointError as e:
            check(name in str(e), f"roadfuse_torch.load, {what} tensor: '{e}'")

    print(f"torch_roundtrip: {len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
