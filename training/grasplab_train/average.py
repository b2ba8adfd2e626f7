"""Average the weights of checkpoints of one training run (stochastic weight averaging, Izmailov et al. 2018),
or of runs fine-tuned from one start (a model soup, Wortsman et al. 2022).

Checkpoints late in one run sit around the same minimum, and so do short fine-tunes of one model on other
data; their mean is usually flatter and generalises a little better than any one of them. A batch-norm
layer's running statistics belong to the weights before it, so they are not averaged but recomputed:
forward passes in training mode over batches drawn as training draws them (same sampler, same shares),
without gradients.

    python -m grasplab_train.average --data /tmp/wds4 --channels ir,depth --centred-share 0.25 \
        --out /tmp/swa/grasp-ir-depth /tmp/tr12/grasp-ir-depth.pt /tmp/tr15/grasp-ir-depth.pt

writes OUT.pt and OUT.onnx; the card stays with the run (add the averaging to it with card.py's status).
"""

import argparse
from pathlib import Path

import torch
from torch import nn

from .data import Split
from .model import GraspNet, load_checkpoint, save_checkpoint
from .train import draw_batch, export_onnx


def average(nets: list[GraspNet]) -> GraspNet:
    """A network whose every parameter is the mean of the given networks' (same shapes); its batch-norm
    statistics are reset, to be recomputed by `recompute_batch_norm`."""
    avg = load_like(nets[0])
    with torch.no_grad():
        for name, p in avg.named_parameters():
            p.copy_(torch.stack([dict(n.named_parameters())[name] for n in nets]).mean(0))
    for m in avg.modules():
        if isinstance(m, nn.modules.batchnorm._BatchNorm):
            m.reset_running_stats()
    return avg


def load_like(net: GraspNet) -> GraspNet:
    """A copy of `net` (architecture and weights)."""
    copy = GraspNet(net.channels, widths=tuple(net.widths), hidden=net.hidden, local=net.local)
    copy.load_state_dict(net.state_dict())
    return copy


def training_batches(split: Split, batches: int, batch: int, extra_poses: int, centred_share: float, seed: int):
    """`batches` inputs (patches [B, C, 224, 224], poses [B, 1 + extra_poses, 3]) drawn and rotated as train.py
    draws them: the coin-flip sampler, further coin-flip poses of each patch, a random k x pi/2 rotation."""
    gen = torch.Generator().manual_seed(seed)
    for _ in range(batches):
        _, patches, poses = draw_batch(split, batch, gen, extra_poses, None, centred_share)
        yield patches, poses


def recompute_batch_norm(net: GraspNet, split: Split, batches: int, batch: int, extra_poses: int,
                         centred_share: float, seed: int) -> GraspNet:
    """Each batch-norm layer's running mean and variance as the cumulative average over `batches` training
    batches (momentum None), drawn and rotated as train.py draws them."""
    for m in net.modules():
        if isinstance(m, nn.modules.batchnorm._BatchNorm):
            m.reset_running_stats()
            m.momentum = None
    net.train()
    with torch.no_grad():
        for patches, poses in training_batches(split, batches, batch, extra_poses, centred_share, seed):
            net.forward_many(patches, poses)
    for m in net.modules():
        if isinstance(m, nn.modules.batchnorm._BatchNorm):
            m.momentum = 0.1
    return net.eval()


def add_statistics_arguments(ap: argparse.ArgumentParser, batches: int) -> None:
    """The options of the training batches that batch-norm statistics are drawn from (this tool's and
    from_onnx's), `batches` the default count."""
    ap.add_argument("--channels", choices=["ir,depth", "depth"], required=True)
    ap.add_argument("--batches", type=int, default=batches, help="training batches for the batch-norm statistics")
    ap.add_argument("--batch", type=int, default=200)
    ap.add_argument("--extra-poses", type=int, default=15)
    ap.add_argument("--centred-share", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", type=Path, help="NAME.pt / NAME.ckpt.pt files of one run")
    ap.add_argument("--data", required=True, type=Path, nargs="+",
                    help="the export(s) the run trained on, several read as one as train.py reads them")
    ap.add_argument("--out", required=True, type=Path, help="path without extension: writes .pt and .onnx")
    add_statistics_arguments(ap, batches=100)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    nets = [load_checkpoint(p) for p in args.checkpoints]
    split = Split(args.data, "train", args.channels)
    net = recompute_batch_norm(average(nets), split, args.batches, args.batch, args.extra_poses,
                               args.centred_share, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(net, args.out.with_suffix(".pt"))
    export_onnx(net, args.out.with_suffix(".onnx"), net.channels)
    print(f"averaged {len(nets)} checkpoints into {args.out.with_suffix('.onnx')}")


if __name__ == "__main__":
    main()
