#!/usr/bin/env python3
"""Plots a roadfuse cross-validation run: learning curves per fold and the fold-wise MaxF.

    scripts/plot_report.py runs/demo_cv                 # writes runs/demo_cv/plots/*.png
    scripts/plot_report.py runs/ablation --out figs     # an ablation: one curve set per model

Reads fold_*/metrics.jsonl (the trainer's log: "step" lines with the training loss, "epoch"
lines with the validation loss and MaxF) and report.json. Needs Debian's matplotlib
(`apt-get install python3-matplotlib`, then run with /usr/bin/python3). Building and testing
roadfuse never need this script.
"""
import argparse
import json
import os
import sys


def read_log(path):
    steps, epochs = [], []
    with open(path) as f:
        for number, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                entry = json.loads(line)
            except json.JSONDecodeError as e:
                sys.exit(f"{path}:{number}: not JSON ({e})")
            if entry.get("kind") == "step":
                steps.append(entry)
            elif entry.get("kind") == "epoch":
                epochs.append(entry)
    return steps, epochs


def fold_dirs(run):
    names = sorted((n for n in os.listdir(run) if n.startswith("fold_")),
                   key=lambda n: int(n.split("_")[1]) if n.split("_")[1].isdigit() else 0)
    return [os.path.join(run, n) for n in names if os.path.isfile(os.path.join(run, n, "metrics.jsonl"))]


def model_runs(root):
    """(name, run folder) for a cv folder, or for each model folder of an ablation."""
    if fold_dirs(root):
        return [(os.path.basename(os.path.normpath(root)), root)]
    out = []
    for name in sorted(os.listdir(root)):
        path = os.path.join(root, name)
        if os.path.isdir(path) and fold_dirs(path):
            out.append((name, path))
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="a `roadfuse cv` or `roadfuse ablate` output folder")
    parser.add_argument("--out", help="output folder (default RUN/plots)")
    args = parser.parse_args()
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        sys.exit("plot_report.py needs matplotlib: apt-get install python3-matplotlib, "
                 "then run it with /usr/bin/python3")
    if not os.path.isdir(args.run):
        sys.exit(f"{args.run}: no such folder")
    runs = model_runs(args.run)
    if not runs:
        sys.exit(f"{args.run}: no fold_*/metrics.jsonl found (not a cv or ablation folder?)")
    out = args.out or os.path.join(args.run, "plots")
    os.makedirs(out, exist_ok=True)
    written = []
    for name, run in runs:
        fig, (ax_loss, ax_maxf) = plt.subplots(1, 2, figsize=(11, 4))
        for i, fold in enumerate(fold_dirs(run)):
            colour = f"C{i % 10}"  # one colour per fold, train and validation alike
            steps, epochs = read_log(os.path.join(fold, "metrics.jsonl"))
            label = os.path.basename(fold)
            if steps:
                per_epoch = max(1, max(s["step"] for s in steps) / max(1, len(epochs) or 1))
                ax_loss.plot([s["step"] / per_epoch for s in steps], [s["loss"] for s in steps],
                             lw=0.8, color=colour, label=f"{label} train")
            if epochs:
                ax_loss.plot([e["epoch"] for e in epochs], [e["val_loss"] for e in epochs], "--",
                             lw=1.2, color=colour, label=f"{label} val")
                ax_maxf.plot([e["epoch"] for e in epochs], [100 * e["val_maxf"] for e in epochs],
                             marker=".", color=colour, label=label)
        ax_loss.set(title=f"{name}: loss", xlabel="epoch", ylabel="BCE")
        ax_maxf.set(title=f"{name}: validation MaxF", xlabel="epoch", ylabel="MaxF (%)")
        for ax in (ax_loss, ax_maxf):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = os.path.join(out, f"{name}_learning_curves.png")
        fig.savefig(path + ".tmp.png", dpi=110)
        os.replace(path + ".tmp.png", path)
        plt.close(fig)
        written.append(path)

    report_path = os.path.join(args.run, "report.json")
    if os.path.isfile(report_path):
        with open(report_path) as f:
            report = json.load(f)
        category = report.get("main_category", "all")
        models = [m for m in report.get("models", []) if m.get("folds")]
        if models:
            fig, ax = plt.subplots(figsize=(max(5, 1.2 * len(models) + 2), 4))
            for i, m in enumerate(models):
                values = [100 * f["perspective"][category]["maxf"] for f in m["folds"]
                          if category in f.get("perspective", {})]
                ax.scatter([i] * len(values), values, s=14, color="tab:blue", zorder=3)
                if values:
                    mean = sum(values) / len(values)
                    ax.hlines(mean, i - 0.3, i + 0.3, color="tab:red")
            ax.set_xticks(range(len(models)))
            ax.set_xticklabels([m.get("name", str(i)) for i, m in enumerate(models)], rotation=30,
                               ha="right", fontsize=8)
            ax.set(ylabel=f"test MaxF, {category} (%)", title="MaxF per fold (red: mean)")
            ax.grid(alpha=0.3, axis="y")
            fig.tight_layout()
            path = os.path.join(out, "maxf_per_fold.png")
            fig.savefig(path + ".tmp.png", dpi=110)
            os.replace(path + ".tmp.png", path)
            plt.close(fig)
            written.append(path)
    for path in written:
        print(path)


if __name__ == "__main__":
    main()
