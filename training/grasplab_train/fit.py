"""Where a model loses on an export's split: the served question (each centred patch's own pose, as training
validates) taken apart by how the pose was drawn and, for positives, by how robust it is.

Run on a split the model was trained on, it says whether a shortfall is one of generalisation (the training
split reads far better than held-out scenes) or of fit (it reads about as badly): the hard negatives beside a
positive and the fragile positives are where a sensor's errors make the exact label hard to tell from the patch.

    python -m grasplab_train.fit --pt /tmp/tr52/grasp-depth.pt --data /tmp/wds12 --split train

prints the centred balanced accuracy at 0.5 (the same figure, for the same poses, as a training run's
`val_centred_balanced` when run on its validation split with --poses equal to its --val-poses), the recall per
robustness band and the specificity per kind of negative.
"""

import argparse
from pathlib import Path

import numpy as np
import torch

from .data import HARD, PROPOSED, Split, centred_poses
from .model import GraspNet, load_checkpoint
from .train import balanced, evaluate

# Robustness bands of the positives (the share of exact positives within the tolerance of the pose).
BANDS = ((0.0, 0.2), (0.2, 0.4), (0.4, 0.6), (0.6, 0.8), (0.8, 1.0))
# pose_kind names (src/dataset.rs, PoseKind); the two kinds training tells apart by the numbers data.py states.
KINDS = {0: "label grid", 1: "uniform", 2: "exact positive", HARD: "hard (beside a positive)", 4: "centre",
         PROPOSED: "proposed"}


def breakdown(net: GraspNet, split: Split, count: int) -> dict:
    """The centred balanced accuracy at 0.5 on `count` centred poses of `split`, with the positives' recall per
    robustness band and the negatives' specificity per pose kind: {"balanced", "positives": [{band, n,
    recall}], "negatives": [{kind, n, specificity}]}."""
    idx = centred_poses(split, count)
    prob = evaluate(net, split, idx)
    truth = split.success[idx].numpy()
    robust, kind = split.robustness[idx].numpy(), split.kind[idx].numpy()
    pos, hit = truth == 1, prob >= 0.5
    positives = []
    for i, (lo, hi) in enumerate(BANDS):
        inside = pos & (robust >= lo) & ((robust < hi) if i < len(BANDS) - 1 else (robust <= hi))
        positives.append({"band": [lo, hi], "n": int(inside.sum()),
                          "recall": float(hit[inside].mean()) if inside.any() else None})
    negatives = []
    for k in np.unique(kind[~pos]):
        of = ~pos & (kind == k)
        negatives.append({"kind": KINDS.get(int(k), str(int(k))), "n": int(of.sum()),
                          "specificity": float((~hit[of]).mean())})
    return {"balanced": balanced(prob, truth, 0.5), "positives": positives, "negatives": negatives}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pt", required=True, type=Path, help="a checkpoint (NAME.pt)")
    ap.add_argument("--data", required=True, type=Path, nargs="+", help="one or more exports, as train --data")
    ap.add_argument("--split", choices=["train", "val"], default="train")
    ap.add_argument("--poses", type=int, default=3000, help="centred poses drawn (train --val-poses)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    net = load_checkpoint(args.pt)
    split = Split(args.data, args.split, "ir,depth" if net.channels == 2 else "depth")
    out = breakdown(net, split, args.poses)
    print(f"{args.split} of {', '.join(map(str, args.data))}: centred balanced accuracy {out['balanced']:.3f}")
    for p in out["positives"]:
        recall = "-" if p["recall"] is None else f"{p['recall']:.3f}"
        print(f"  positives, robustness {p['band'][0]:.1f}-{p['band'][1]:.1f}: {p['n']:5d}, recall {recall}")
    for n in out["negatives"]:
        print(f"  negatives, {n['kind']}: {n['n']:5d}, specificity {n['specificity']:.3f}")


if __name__ == "__main__":
    main()
