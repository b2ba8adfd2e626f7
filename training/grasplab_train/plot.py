"""Training curves of several models on the same axes (thesis Fig. 3.15-3.16).

    python -m grasplab_train.plot --out ../models ../models/grasp-ir-depth.log.jsonl ../models/grasp-depth.log.jsonl
"""

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path: Path):
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def smooth(values, k=25):
    out, acc = [], []
    for v in values:
        acc.append(v)
        acc = acc[-k:]
        out.append(sum(acc) / len(acc))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("logs", nargs="+", type=Path)
    args = ap.parse_args(argv)
    runs = {p.name.replace(".log.jsonl", ""): read(p) for p in args.logs}

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, recs in runs.items():
        ax.plot([r["step"] for r in recs], smooth([r["loss"] for r in recs]), label=name)
    ax.set_xlabel("step (batch of 200)")
    ax.set_ylabel("training loss (cross-entropy, smoothed)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "training-loss.png", dpi=100)

    # The served question, where a log has it: balanced accuracy on the validation split's centred patches.
    centred = any("val_centred_balanced" in r for recs in runs.values() for r in recs)
    panels = ["accuracy", "precision", "recall"] + (["centred"] if centred else [])
    fig, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels), 4), sharey=True)
    for metric, ax in zip(panels, axes):
        for name, recs in runs.items():
            if metric == "centred":
                v = [r for r in recs if "val_centred_balanced" in r]
                ax.plot([r["step"] for r in v], [r["val_centred_balanced"] for r in v], marker="o", label=name)
            else:
                v = [r for r in recs if "val" in r]
                ax.plot([r["step"] for r in v], [r["val"][metric] for r in v], marker="o", label=name)
        ax.set_title("balanced accuracy, centred poses" if metric == "centred" else f"validation {metric} (threshold 0.5)")
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
    axes[0].set_ylim(0, 1)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(args.out / "training-validation.png", dpi=100)


if __name__ == "__main__":
    main()
