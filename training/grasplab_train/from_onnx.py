"""A trainable checkpoint (NAME.pt) from a served model (NAME.onnx), to resume training from a shipped model
whose PyTorch checkpoint is not at hand.

    python -m grasplab_train.from_onnx --onnx ../models/grasp-ir-depth.onnx --data /tmp/wds5 --channels ir,depth \
        --out /tmp/tr16/grasp-ir-depth.pt

The served graph (`ServedModel`) keeps every weight but not the batch-norm layers: each is folded into the
layer before it. The network rebuilt from it computes the same function in eval mode whatever the batch-norm
statistics, so they are chosen for training: each batch-norm layer gets the mean and variance of its input over
training batches drawn as train.py draws them, and a scale and shift that undo them. A resumed run then starts
where the served model is, in training mode too (batch statistics close to the running ones), instead of
renormalising every layer at its first step. Adam's state is not in the graph; the resumed run restarts it.

NAME.json and NAME.log.jsonl beside the ONNX file (the card and the training log, as `models/` ships them) are
copied beside the checkpoint, so that the resumed run continues the step count and hands the card's phases on.
"""

import argparse
import shutil
from pathlib import Path

import numpy as np
import onnx
import torch
from onnx import numpy_helper
from torch import nn

from .average import add_statistics_arguments, training_batches
from .data import Split
from .model import POSE_FEATURES, GraspNet, ServedModel, save_checkpoint


class NotServedGraph(ValueError):
    """The ONNX file is not a graph that `ServedModel` exported."""


def served_weights(path: Path) -> dict:
    """The served graph's weights by role: `convs` [(weight, bias)] in trunk order, `fc1_map` [F, H],
    `fc1_bias` [H], `fc1_pose` [POSE_FEATURES, H], `fc1_local` [H, L] or None, `fc2` [H, H], `fc2_bias` [H],
    `out` [H], `out_bias` [] (the success logit minus the failure logit)."""
    model = onnx.load(str(path))
    inits = {i.name: numpy_helper.to_array(i) for i in model.graph.initializer}
    convs, matmuls, adds = [], [], []
    for node in model.graph.node:
        weights = [inits[x] for x in node.input if x in inits]
        if node.op_type == "Conv":
            if len(weights) != 2:
                raise NotServedGraph(f"{path}: a Conv without a folded bias")
            convs.append((weights[0], weights[1]))
        elif node.op_type == "MatMul" and weights:
            matmuls.append(weights[0])
        elif node.op_type == "Add" and weights:
            adds.append(weights[0])
    if len(matmuls) not in (4, 5) or len(adds) != 3:
        raise NotServedGraph(f"{path}: {len(matmuls)} weight matmuls and {len(adds)} bias adds, "
                             "not the served classifier's 4 (5 with local features) and 3")
    local = len(matmuls) == 5
    fc1_map, fc1_pose = matmuls[0], matmuls[1]
    fc1_local = matmuls[2] if local else None
    fc2, out = matmuls[-2], matmuls[-1]
    if fc1_pose.shape[0] != POSE_FEATURES or out.ndim != 1:
        raise NotServedGraph(f"{path}: fc1's pose part is {fc1_pose.shape}, the output weight {out.shape}")
    return {"convs": convs, "fc1_map": fc1_map, "fc1_bias": adds[0], "fc1_pose": fc1_pose, "fc1_local": fc1_local,
            "fc2": fc2, "fc2_bias": adds[1], "out": out, "out_bias": adds[2]}


def rebuild(w: dict) -> GraspNet:
    """The network in eval mode computing the served function: batch-norms as identities plus the folded biases,
    fc3's failure logit zero."""
    channels = w["convs"][0][0].shape[1]
    widths = tuple(c[0].shape[0] for c in w["convs"])
    hidden = w["fc2"].shape[0]
    net = GraspNet(channels, widths=widths, hidden=hidden, local=w["fc1_local"] is not None)
    t = lambda a: torch.from_numpy(np.array(a, dtype=np.float32))  # noqa: E731
    convs = [m for m in net.trunk.modules() if isinstance(m, nn.Conv2d)]
    norms = [m for m in net.trunk.modules() if isinstance(m, nn.BatchNorm2d)]
    if len(convs) != len(w["convs"]):
        raise NotServedGraph(f"{len(w['convs'])} convolutions, the network has {len(convs)}")
    with torch.no_grad():
        for conv, bn, (weight, bias) in zip(convs, norms, w["convs"]):
            conv.weight.copy_(t(weight))
            identity(bn, t(bias))
        parts = [t(w["fc1_map"]).T, t(w["fc1_pose"]).T] + ([t(w["fc1_local"])] if net.local else [])
        net.fc1.weight.copy_(torch.cat(parts, dim=1))
        net.fc1.bias.copy_(t(w["fc1_bias"]))
        identity(net.bn1, torch.zeros(hidden))
        net.fc2.weight.copy_(t(w["fc2"]).T)
        net.fc2.bias.copy_(t(w["fc2_bias"]))
        identity(net.bn2, torch.zeros(hidden))
        net.fc3.weight.zero_()
        net.fc3.weight[1].copy_(t(w["out"]))
        net.fc3.bias.zero_()
        net.fc3.bias[1].copy_(t(w["out_bias"]).reshape(()))
    return net.eval()


def identity(bn: nn.modules.batchnorm._BatchNorm, shift: torch.Tensor) -> None:
    """In eval mode: x -> x + shift."""
    bn.running_mean.zero_()
    bn.running_var.fill_(1.0 - bn.eps)
    bn.weight.fill_(1.0)
    bn.bias.copy_(shift)


def calibrate(net: GraspNet, batches) -> GraspNet:
    """Gives every batch-norm layer of `net` (as `rebuild` left them) its input's mean m and variance v over
    `batches` ((patches, poses) pairs), scale sqrt(v + eps) and shift m + its shift: the same eval-mode function."""
    norms = [m for m in net.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    sums = {id(m): [0, 0.0, 0.0] for m in norms}

    def record(module, inputs, _output):
        x = inputs[0].double()
        x = x.transpose(0, 1).reshape(x.shape[1], -1)  # [channels, everything else]
        s = sums[id(module)]
        s[0] += x.shape[1]
        s[1] = s[1] + x.sum(1)
        s[2] = s[2] + (x * x).sum(1)

    hooks = [m.register_forward_hook(record) for m in norms]
    net.eval()
    with torch.no_grad():
        for patches, poses in batches:
            net.forward_many(patches, poses)
    for h in hooks:
        h.remove()
    with torch.no_grad():
        for m in norms:
            n, s1, s2 = sums[id(m)]
            mean = s1 / n
            var = (s2 / n - mean * mean).clamp_min(0.0)
            shift = m.bias.clone()
            m.running_mean.copy_(mean.float())
            m.running_var.copy_(var.float())
            m.weight.copy_(torch.sqrt(var + m.eps).float())
            m.bias.copy_((mean + shift.double()).float())
    return net


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--onnx", required=True, type=Path, help="a served model, e.g. ../models/grasp-ir-depth.onnx")
    ap.add_argument("--data", required=True, type=Path, help="an export to draw the batch-norm statistics from")
    ap.add_argument("--out", required=True, type=Path, help="NAME.pt to write")
    add_statistics_arguments(ap, batches=50)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    net = rebuild(served_weights(args.onnx))
    split = Split(args.data, "train", args.channels)
    if split.patches.shape[1] != net.channels:
        raise SystemExit(f"{args.onnx} takes {net.channels} channels, --channels {args.channels} gives "
                         f"{split.patches.shape[1]}")
    patches, poses = next(training_batches(split, 1, 8, args.extra_poses, 0.0, args.seed + 1))
    before = ServedModel(net)(patches, poses)
    calibrate(net, training_batches(split, args.batches, args.batch, args.extra_poses, args.centred_share, args.seed))
    after = ServedModel(net)(patches, poses)
    drift = (after - before).abs().max().item()
    if drift > 1e-4:
        raise SystemExit(f"calibration changed the served function by {drift:.2e}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(net, args.out)
    for suffix in (".json", ".log.jsonl"):
        beside = args.onnx.with_suffix("").with_suffix(suffix)
        if beside.exists():
            shutil.copyfile(beside, args.out.with_suffix("").with_suffix(suffix))
    print(f"{args.out}: {net.channels} channels, widths {net.widths}, local {net.local}; "
          f"served function unchanged (max difference {drift:.1e})")


if __name__ == "__main__":
    main()
