"""Train one grasp classifier on a `grasplab dataset` export and export it to ONNX with its card.

    python -m grasplab_train.train --data DS --channels ir,depth --out ../models/grasp-ir-depth --steps 800
"""

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from .card import phases
from .data import Split, balanced_batch, centred_poses, check_weights, read_index
from .model import (DEFAULT_HIDDEN, DEFAULT_WIDTHS, LOCAL_OFFSETS, GraspNet, ServedModel, flip_rows, load_checkpoint,
                    rotate, save_checkpoint)


# Robustness at which a graded positive's target reaches 1 (--graded-floor).
GRADED_FULL = 0.6


def graded_target(success: torch.Tensor, robustness: torch.Tensor, floor: float) -> torch.Tensor:
    """The success probability a pose is trained towards: 0 for a negative; for a positive, `floor` rising
    linearly with its exact robustness to 1 at GRADED_FULL (floor 0: every positive 1, the plain classes).

    A positive's score then says how many of the small position and angle errors around it still grasp: every
    positive stays above 0.5 when the floor is, and only robust ones pass a high threshold.
    """
    if floor <= 0:
        return success.float()
    rise = torch.clamp(robustness / GRADED_FULL, max=1.0)
    return torch.where(success == 1, floor + (1 - floor) * rise, torch.zeros_like(rise))


def metrics(prob: np.ndarray, truth: np.ndarray, threshold: float) -> dict:
    pred = prob >= threshold
    tp = int(np.sum(pred & (truth == 1)))
    fp = int(np.sum(pred & (truth == 0)))
    fn = int(np.sum(~pred & (truth == 1)))
    tn = int(np.sum(~pred & (truth == 0)))
    return {
        "accuracy": (tp + tn) / max(1, len(truth)),
        "precision": tp / max(1, tp + fp),
        "recall": tp / max(1, tp + fn),
    }


def balanced(prob: np.ndarray, truth: np.ndarray, threshold: float) -> float:
    """Mean of recall and specificity at `threshold` (SPEC §9)."""
    pred = prob >= threshold
    pos, neg = truth == 1, truth == 0
    recall = float(np.sum(pred & pos)) / max(1, int(np.sum(pos)))
    specificity = float(np.sum(~pred & neg)) / max(1, int(np.sum(neg)))
    return 0.5 * (recall + specificity)


@torch.no_grad()
def evaluate(net: GraspNet, split: Split, idx: torch.Tensor, batch: int = 500) -> np.ndarray:
    net.eval()
    out = []
    for i in range(0, len(idx), batch):
        p, q, _ = split.gather(idx[i : i + batch])
        out.append(torch.softmax(net(p, q), dim=1)[:, 1].numpy())
    net.train()
    return np.concatenate(out) if out else np.zeros(0)


_TURNS = [lambda p, q, r=r: rotate(p, q, r) for r in range(1, 4)]
# train --views: the moves besides the patch as cut (view 0) that a patch may draw, each with its sampler's words
# on the card. Every quarter turn (the thesis's); only a top-to-bottom mirror; or all eight of the square's
# symmetries (views 1-3 the turns, 4-7 the mirror of the patch turned by 0-3).
VIEW_MOVES = {
    "turns": (_TURNS, "random rotation by k*pi/2"),
    "rows": ([flip_rows], "mirrored top to bottom at a coin flip (rows kept as rows: no turn)"),
    "dihedral": (_TURNS + [lambda p, q, r=r: flip_rows(*rotate(p, q, r)) for r in range(4)],
                 "random rotation by k*pi/2, then mirrored top to bottom at a coin flip (the square's eight "
                 "symmetries)"),
}
VIEWS = tuple(VIEW_MOVES)


def draw_batch(split: Split, size: int, gen: torch.Generator, extra_poses: int, hard_share: float | None = None,
               centred_share: float = 0.0, proposed_share: float = 0.0, views: str = "turns"):
    """One training batch: `size` poses by the thesis's coin-flip sampler, `extra_poses` further coin-flip poses
    of each one's patch, and each patch with its poses seen another way: a random k x pi/2 rotation (`views`
    "turns"), mirrored top to bottom at a coin flip ("rows", `flip_rows`), or one of the eight (a random
    quarter turn, then mirrored at a coin flip: "dihedral"). Returns the pose indices
    [B, 1 + K], the patches [B, C, 224, 224] and the rotated poses [B, 1 + K, 3]."""
    return draw_paired_batch(split, size, gen, extra_poses, hard_share, centred_share, proposed_share, False,
                             views)[:3]


def draw_paired_batch(split: Split, size: int, gen: torch.Generator, extra_poses: int, hard_share: float | None,
                      centred_share: float, proposed_share: float, paired: bool, views: str = "turns"):
    """`draw_batch`'s batch and, when `paired` (a split read with `noise_free`), each patch's noise-free depth
    channel [B, 1, 224, 224] turned with it (else None): the same draws either way."""
    idx = balanced_batch(split, size, gen, hard_share, centred_share, proposed_share)
    extra = split.more_poses(split.pose_patch[idx], extra_poses, gen)
    all_idx = torch.cat([idx.unsqueeze(1), extra], dim=1)
    patches = split.patches[split.pose_patch[idx]].float()
    if paired:
        patches = torch.cat([patches, split.noise_free_depth(split.pose_patch[idx]).float()], dim=1)
    poses = split.poses[all_idx]
    kk = poses.shape[1]
    # Each patch draws one of its views; view 0 is the patch as cut.
    moves = VIEW_MOVES[views][0]
    k = torch.randint(1 + len(moves), (len(idx),), generator=gen)
    for r, move in enumerate(moves, start=1):
        sel = torch.nonzero(k == r).flatten()
        if len(sel):
            rp, rq = move(patches[sel], poses[sel].reshape(-1, 3))
            patches[sel] = rp
            poses[sel] = rq.reshape(len(sel), kk, 3)
    if paired:
        return all_idx, patches[:, :-1].contiguous(), poses, patches[:, -1:].contiguous()
    return all_idx, patches, poses, None


def noise_free_terms(net: GraspNet, teacher: GraspNet, patches: torch.Tensor, noise_free: torch.Tensor,
                     poses: torch.Tensor):
    """The student's logits [B, K, 2] on the sensor's patches, and the two consistency terms against a frozen
    `teacher` shown the same patches with the noise-free depth in place of the sensor's (the IR unchanged):
    the trunk maps' squared difference relative to the teacher map's mean square, and the cross-entropy of the
    student's pose probabilities against the teacher's."""
    logits, fmap = net.forward_with_map(patches, poses)
    with torch.no_grad():
        clean = torch.cat([patches[:, :-1], noise_free], dim=1)
        t_logits, t_map = teacher.forward_with_map(clean, poses)
        t_prob = torch.softmax(t_logits, dim=-1)
    features = ((fmap - t_map) ** 2).mean() / (t_map ** 2).mean().clamp(min=1e-8)
    distill = -(t_prob * torch.log_softmax(logits, dim=-1)).sum(-1).mean()
    return logits, features, distill


def augment_ir(patches: torch.Tensor, gen: torch.Generator, share: float) -> torch.Tensor:
    """The IR channel (channel 0 of a Depth-IR batch) of a `share` of the patches given another look, in place:
    a sensor or renderer not ours images the same surfaces with another exposure curve, shading, noise and
    projector pattern, and a network that learned one look of IR misreads the rest. Of those drawn, a tenth lose
    their IR altogether (as a request without IR is served: all 0); the rest get a gamma exp(N(0, 0.5)), a linear
    shading gradient of up to +-40 %, Gaussian noise of sd up to 8 % of the range, and in a third bright dots of a
    projector (0.5-4 % of pixels); each is then min-max normalised to [0, 255] again, as the server normalises.
    The depth channel is left as it is."""
    n = patches.shape[0]
    sel = torch.nonzero(torch.rand(n, generator=gen) < share).flatten()
    if len(sel) == 0:
        return patches
    ir = patches[sel, 0] / 255.0
    s, h, w = ir.shape
    u = lambda *shape: torch.rand(*shape, generator=gen)  # noqa: E731
    gamma = torch.exp(0.5 * torch.randn(s, 1, 1, generator=gen))
    ir = ir.clamp(min=0).pow(gamma)
    ys = torch.linspace(-1, 1, h).view(1, h, 1)
    xs = torch.linspace(-1, 1, w).view(1, 1, w)
    gx, gy = (u(s, 1, 1) - 0.5) * 0.8, (u(s, 1, 1) - 0.5) * 0.8
    ir = ir * (1 + gx * xs + gy * ys)
    ir = ir + u(s, 1, 1) * 0.08 * torch.randn(s, h, w, generator=gen)
    dotted = torch.nonzero(u(s) < 1 / 3).flatten()
    if len(dotted):
        density = 0.005 + 0.035 * u(len(dotted), 1, 1)
        r = u(len(dotted), h, w)
        # A dot where r < density, its brightness 0.3-0.8 from where r falls in that interval.
        ir[dotted] = ir[dotted] + (r < density).float() * (0.3 + 0.5 * r / density)
    lo = ir.amin(dim=(1, 2), keepdim=True)
    hi = ir.amax(dim=(1, 2), keepdim=True)
    ir = (ir - lo) / (hi - lo).clamp(min=1e-6) * 255.0
    ir = ir * (u(s, 1, 1) >= 0.1).float()
    patches[sel, 0] = ir
    return patches


# Patch pixels around the centre in which a reading sets the reference depth: the server's 2 image pixels
# (patch::reference_units) at a typical patch scale of about 4.5 patch pixels per image pixel.
REFERENCE_WINDOW = 9


def augment_dark_dropout(patches: torch.Tensor, gen: torch.Generator, share: float,
                         eligible: torch.Tensor | None = None) -> torch.Tensor:
    """The depth of a `share` of a Depth-IR batch's patches loses its dark surfaces, in place: an active stereo
    sensor finds no match where the projector's dots drown in a dark surface's noise, and loses a black part
    whole (real frames and pybullet's scenes lose a tenth of their graspable points so, synth's exports 1-3 %).
    A surface is dark where the IR's local brightness (its brightest pixel within 3 px, averaged over 9 x 9)
    falls below a threshold drawn from 15-70 of its 0-255; its depth becomes 0 (no reading). The labels stay,
    since they come from the noise-free depth. Where the crop centre loses its readings, the depth is
    re-referenced as the server does for such a patch: to the median reading of the smallest window around the
    centre that still holds one (relative-40mm: v - v_ref + 128, clipped to 1..255). `eligible` ([B] bool)
    limits it to some patches: an IR image of a projector's dots (a matching sensor's own) is dark between its
    dots on every surface, and its sensor has lost its dark surfaces already."""
    n = patches.shape[0]
    # Patches without IR (all 0) say nothing about what is dark.
    has_ir = patches[:, 0].amax(dim=(1, 2)) > 0
    if eligible is not None:
        has_ir &= eligible
    sel = torch.nonzero((torch.rand(n, generator=gen) < share) & has_ir).flatten()
    if len(sel) == 0:
        return patches
    ir, depth = patches[sel, 0:1], patches[sel, 1]
    # The local brightness: the brightest pixel within 3 px (a projector's dots light every lit surface, and the
    # gaps between them are not dark surfaces), averaged over 9 x 9.
    lit = nn.functional.max_pool2d(ir, 7, stride=1, padding=3)
    smooth = nn.functional.avg_pool2d(lit, 9, stride=1, padding=4, count_include_pad=False)[:, 0]
    threshold = 15 + 55 * torch.rand(len(sel), 1, 1, generator=gen)
    depth = torch.where(smooth < threshold, torch.zeros_like(depth), depth)
    side = max(depth.shape[1:])
    for k in range(len(sel)):
        d = depth[k]
        r = REFERENCE_WINDOW
        if centre_reading(d, r) is not None:
            continue
        while r < side:
            r += REFERENCE_WINDOW
            ref = centre_reading(d, r)
            if ref is not None:
                depth[k] = re_reference(d, ref)
                break
    patches[sel, 1] = depth
    return patches


def centre_reading(depth: torch.Tensor, r: int) -> torch.Tensor | None:
    """The median reading within `r` patch pixels of the centre of a relative depth patch [H, W] (0: no
    reading), or None where there is none: what the server references a patch to."""
    h, w = depth.shape
    cy, cx = h // 2, w // 2
    window = depth[max(0, cy - r) : cy + r + 1, max(0, cx - r) : cx + r + 1]
    read = window[window > 0]
    return read.median() if len(read) else None


def re_reference(depth: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """A relative depth patch [H, W] read against the reading `ref` instead (relative-40mm: v - ref + 128,
    clipped to 1..255); no reading stays 0."""
    return torch.where(depth > 0, (depth - ref + 128).clamp(1, 255), depth)


def square_max(x: torch.Tensor, r: int) -> torch.Tensor:
    """The maximum of [H, W] over each (2r+1)² square, as a row's then a column's (the same, and far cheaper)."""
    x = nn.functional.max_pool2d(x[None, None], (1, 2 * r + 1), stride=1, padding=(0, r))
    return nn.functional.max_pool2d(x, (2 * r + 1, 1), stride=1, padding=(r, 0))[0, 0]


def augment_edge_spread(patches: torch.Tensor, gen: torch.Generator, share: float, depth_channel: int,
                        radius: tuple[int, int] = (4, 16)) -> torch.Tensor:
    """The depth of a `share` of a batch's patches seen as a stereo matcher sees it, in place: a window across a
    depth step reports one of its two surfaces, so one side spreads past the edge by up to the window's half
    width (1-4 image pixels, about 4-16 patch pixels at a typical patch scale). Half of those drawn spread
    their nearer surfaces (a grey dilation of the relative depth, where larger is nearer: parts grow over the
    floor, gaps close), half their farther ones (an erosion: parts shrink), by a radius drawn from `radius`.
    Missing readings neither spread nor are spread over by an erosion; a dilation fills the small ones, as a
    matcher's window does. The patch is then re-referenced as the server references it: its median reading
    within `REFERENCE_WINDOW` of the centre becomes 128. The labels stay, since they come from the noise-free
    depth."""
    n = patches.shape[0]
    sel = torch.nonzero(torch.rand(n, generator=gen) < share).flatten()
    if len(sel) == 0:
        return patches
    for k in sel.tolist():
        d = patches[k, depth_channel]
        r = int(torch.randint(radius[0], radius[1] + 1, (1,), generator=gen))
        hole = d == 0
        if torch.rand(1, generator=gen).item() < 0.5:
            out = square_max(d, r)
        else:
            # Holes as 256 so that the minimum passes over them, and stay holes.
            out = -square_max(-torch.where(hole, torch.full_like(d, 256.0), d), r)
            out = torch.where(hole | (out > 255), torch.zeros_like(d), out)
        ref = centre_reading(out, REFERENCE_WINDOW)
        if ref is not None:
            out = re_reference(out, ref)
        patches[k, depth_channel] = out
    return patches


def export_onnx(net: GraspNet, path: Path, channels: int):
    served = ServedModel(net).eval()
    patches = torch.rand(2, channels, 224, 224) * 255
    poses = torch.rand(2, 5, 3) * torch.tensor([223.0, 223.0, math.pi])
    torch.onnx.export(
        served,
        (patches, poses),
        str(path),
        input_names=["patches", "poses"],
        output_names=["success"],
        dynamic_axes={"patches": {0: "P"}, "poses": {0: "P", 1: "N"}, "success": {0: "P", 1: "N"}},
        opset_version=17,
        dynamo=False,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", required=True, type=Path, nargs="+",
                    help="one `grasplab dataset` export, or several trained on as one (same channels and gripper)")
    ap.add_argument("--data-weight", type=int, nargs="+", default=None,
                    help="one whole number per --data export: how many times as often as its size alone gives each "
                         "export's poses are drawn (default: 1 each), e.g. --data-weight 1 1 2 1 for the third twice")
    ap.add_argument("--channels", choices=["ir,depth", "depth"], required=True)
    ap.add_argument("--out", required=True, type=Path, help="path without extension: writes .onnx, .json, .log.jsonl")
    ap.add_argument("--val-data", type=Path, nargs="+",
                    help="validate on these exports' validation splits only (default: every --data), e.g. to keep "
                         "four Depth-IR exports' patches within memory")
    ap.add_argument("--steps", type=int, default=800)
    ap.add_argument("--batch", type=int, default=200)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--val-every", type=int, default=100)
    ap.add_argument("--val-poses", type=int, default=6000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--widths", type=lambda v: tuple(int(w) for w in v.split(",")), default=None,
                    help="the trunk's five convolutions' channels (default 8,16,16,16,16); with --resume, wider than "
                         "the checkpoint's widens it (GraspNet.widened), the same function until trained")
    ap.add_argument("--hidden", type=int, default=None,
                    help="units in each hidden layer (default 64); with --resume, as --widths")
    ap.add_argument("--local", action="store_true",
                    help="add local features (the trunk's last map read along each pose's closing axis) to fc1's "
                         "per-pose part; a resumed network without them gets them, starting at zero weight")
    ap.add_argument("--extra-poses", type=int, default=15,
                    help="further poses of each sampled patch in the loss (coin-flip balanced); 0 = the thesis's one pose")
    ap.add_argument("--lr-min", type=float, default=5e-5, help="cosine decay of the learning rate down to this")
    ap.add_argument("--pos-weight", type=float, default=1.0,
                    help="weight of the positive class in the loss; >1 trades precision for recall at a fixed threshold")
    ap.add_argument("--hard-share", type=float, default=None,
                    help="share of each batch's negatives drawn from the hard negatives (pose_kind 3); default: the export's mix")
    ap.add_argument("--centred-share", type=float, default=0.5,
                    help="share of each batch drawn from the poses of centred patches (patch_class 3: cut around one "
                         "pose as /classify cuts it), where the export has them")
    ap.add_argument("--proposed-share", type=float, default=0.0,
                    help="share of each batch drawn, balanced by class, from the poses of proposed patches (pose_kind 5: "
                         "positive on the sensor depth, classed by exact geometry; grasplab dataset --proposed N)")
    ap.add_argument("--graded-floor", type=float, default=0.0,
                    help=f"train a positive pose towards FLOOR + (1 - FLOOR) * min(1, robustness / {GRADED_FULL}) instead of 1, "
                         "its exact robustness from pose_robustness.npy (0: plain classes)")
    ap.add_argument("--views", choices=VIEWS, default="turns",
                    help="how each patch is shown: at a random quarter turn (turns, the thesis's), mirrored top to "
                         "bottom at a coin flip (rows: the stereo baseline stays along the patch's x, as /classify "
                         "cuts it), or at a random quarter turn and then mirrored at a coin flip (dihedral: all "
                         "eight symmetries of the square)")
    ap.add_argument("--ir-augment", type=float, default=0.0,
                    help="share of each Depth-IR batch whose IR gets another look (augment_ir: exposure curve, "
                         "shading, noise, projector dots, or no IR); 0: none")
    ap.add_argument("--dark-dropout", type=float, default=0.0,
                    help="share of each batch whose depth loses its dark surfaces (augment_dark_dropout: no reading "
                         "where the smoothed IR is dark, re-referenced where the centre is lost; a Depth run reads the "
                         "export's IR for it and trains on the depth alone); 0: none")
    ap.add_argument("--dark-dropout-on", type=lambda v: [int(k) for k in v.split(",")], default=None,
                    help="the exports (0-based, in --data order) whose patches --dark-dropout applies to, e.g. those "
                         "of a sensor with rules whose IR is shaded, not a matcher's dot image; default all")
    ap.add_argument("--edge-spread", type=float, default=0.0,
                    help="share of each batch whose depth spreads one side of its depth steps over the other, as a "
                         "stereo matcher's windows do (augment_edge_spread: a grey dilation or erosion of 4-16 patch "
                         "pixels, re-referenced at the centre); 0: none")
    ap.add_argument("--teacher", type=Path,
                    help="a frozen network (NAME.pt) shown each training patch with its noise-free depth "
                         "(grasplab dataset --noise-free-pairs) for --noise-free-features / --noise-free-distill")
    ap.add_argument("--noise-free-features", type=float, default=0.0,
                    help="weight of the trunk maps' difference between the network on the sensor's patch and "
                         "--teacher on the noise-free one, relative to the teacher map's mean square; 0: none")
    ap.add_argument("--noise-free-distill", type=float, default=0.0,
                    help="weight of the cross-entropy of the network's pose probabilities on the sensor's patch "
                         "against --teacher's on the noise-free one; 0: none")
    ap.add_argument("--resume", type=Path,
                    help="continue from NAME.pt; steps count on from its log NAME.log.jsonl, the Adam state comes from "
                         "NAME.opt.pt and the random state from NAME.rng.pt when there are (a periodic checkpoint), "
                         "else they restart")
    ap.add_argument("--checkpoint-every", type=int, default=100,
                    help="every N steps write OUT.ckpt.pt, OUT.ckpt.opt.pt, OUT.ckpt.rng.pt and OUT.ckpt.log.jsonl, so that "
                         "a run killed at any point resumes with --resume OUT.ckpt.pt and draws the batches it "
                         "would have drawn (0: only at the end)")
    args = ap.parse_args(argv)
    try:
        check_weights(args.data_weight, len(args.data))
    except ValueError as e:
        raise SystemExit(f"--data-weight: {e}") from e

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    gen = torch.Generator().manual_seed(args.seed)
    index = read_index(args.data)
    val_index = read_index(args.val_data) if args.val_data else index
    if args.val_data:
        read_index(list(args.data) + list(args.val_data))  # raises unless their patches mean the same things
    # A Depth run with --dark-dropout reads the IR of its training patches too, to find the dark surfaces, and
    # hands the network their depth alone.
    ir_for_dropout = args.dark_dropout > 0 and args.channels == "depth"
    paired = args.noise_free_features > 0 or args.noise_free_distill > 0
    if paired and args.teacher is None:
        raise SystemExit("--noise-free-features and --noise-free-distill need --teacher")
    if paired and (args.dark_dropout > 0 or args.edge_spread > 0):
        raise SystemExit("--noise-free-features and --noise-free-distill do not combine with the depth augmentations")
    try:
        train = Split(args.data, "train", "ir,depth" if ir_for_dropout else args.channels, args.data_weight,
                      noise_free=paired)
    except ValueError as e:
        raise SystemExit(f"--data: {e}") from e
    val = Split(args.val_data or args.data, "val", args.channels)
    print(f"train: {train.summary()}\nval: {val.summary()}", flush=True)
    channels = val.patches.shape[1]
    net = GraspNet(channels, widths=args.widths or DEFAULT_WIDTHS, hidden=args.hidden or DEFAULT_HIDDEN, local=args.local)
    first_step, history_before, seconds_before = 1, [], 0.0
    gained_local = gained_ir = widened = False
    if args.resume:
        net = load_checkpoint(args.resume).train()
        widths, hidden = list(args.widths or net.widths), args.hidden or net.hidden
        if (widths, hidden) != (net.widths, net.hidden):
            widened_from = f"widths {net.widths}, hidden {net.hidden}"
            try:
                net, widened = net.widened(widths, hidden), True
            except ValueError as e:
                raise SystemExit(f"--resume {args.resume}: {e}") from e
        if args.local and not net.local:
            net, gained_local = net.with_local(), True
        if net.channels == 1 and channels == 2:
            net, gained_ir = net.with_ir(), True
        elif net.channels != channels:
            raise SystemExit(f"--resume {args.resume} has {net.channels} input channel(s); --channels {args.channels} "
                             f"needs {channels}")
        old_log = args.resume.with_suffix(".log.jsonl")
        history_before = [json.loads(line) for line in old_log.read_text().splitlines() if line.strip()]
        first_step = history_before[-1]["step"] + 1
        seconds_before = history_before[-1]["seconds"]
    teacher = None
    if paired:
        teacher = load_checkpoint(args.teacher).eval()
        for p in teacher.parameters():
            p.requires_grad_(False)
        if teacher.channels != channels:
            raise SystemExit(f"--teacher {args.teacher} has {teacher.channels} input channel(s); --channels "
                             f"{args.channels} needs {channels}")
    opt = torch.optim.Adam(net.parameters(), lr=args.lr, betas=(0.9, 0.999), eps=1e-8)
    resumed_adam = False
    # Adam's state belongs to the parameters it was saved with; a network that just gained local features
    # has a wider fc1 (an IR channel, a wider first convolution; a widened network, every layer), so it restarts.
    if args.resume and args.resume.with_suffix(".opt.pt").exists() and not (gained_local or gained_ir or widened):
        opt.load_state_dict(torch.load(args.resume.with_suffix(".opt.pt"), weights_only=True))
        resumed_adam = True
    # A killed run goes on with the random state it had, so that it draws the batches (and augmentations) the run
    # would have drawn; without it the sampler restarts at the seed and replays the first steps' draws.
    resumed_rng = False
    if args.resume and args.resume.with_suffix(".rng.pt").exists():
        rng = torch.load(args.resume.with_suffix(".rng.pt"), weights_only=True)
        gen.set_state(rng["sampler"])
        torch.set_rng_state(rng["torch"])
        resumed_rng = True
    # A positive weight w moves the loss optimum from p to w·p / (w·p + 1 − p): the same ranking, surer positives.
    loss_fn = nn.CrossEntropyLoss(weight=torch.tensor([1.0, args.pos_weight]))
    val_idx = torch.randperm(len(val), generator=torch.Generator().manual_seed(99))[: args.val_poses]
    val_truth = val.success[val_idx].numpy()
    # The served question: the pose each centred validation patch was cut for (SPEC §9's balanced accuracy).
    centred_idx = centred_poses(val, args.val_poses)
    centred_truth = val.success[centred_idx].numpy()

    args.out.parent.mkdir(parents=True, exist_ok=True)
    log_path = args.out.with_suffix(".log.jsonl")
    log = log_path.open("w")
    for rec in history_before:
        log.write(json.dumps(rec) + "\n")
    started = time.time() - seconds_before
    history = []
    last = first_step + args.steps - 1
    total_steps = last
    for step in range(first_step, last + 1):
        lr = args.lr_min + 0.5 * (args.lr - args.lr_min) * (1 + math.cos(math.pi * (step - 1) / max(1, total_steps)))
        for group in opt.param_groups:
            group["lr"] = lr
        all_idx, patches, poses, noise_free = draw_paired_batch(train, args.batch, gen, args.extra_poses,
                                                                args.hard_share, args.centred_share,
                                                                args.proposed_share, paired, args.views)
        # Dark surfaces are found in the IR as the sensor imaged it, before augment_ir changes its look.
        if args.dark_dropout > 0:
            eligible = None
            if args.dark_dropout_on is not None:
                source = train.patch_source[train.pose_patch[all_idx[:, 0]]]
                eligible = torch.isin(source, torch.tensor(args.dark_dropout_on))
            patches = augment_dark_dropout(patches, gen, args.dark_dropout, eligible)
        if ir_for_dropout:
            patches = patches[:, 1:]
        if args.ir_augment > 0 and args.channels == "ir,depth":
            patches = augment_ir(patches, gen, args.ir_augment)
        if args.edge_spread > 0:
            patches = augment_edge_spread(patches, gen, args.edge_spread, patches.shape[1] - 1)
        target = graded_target(train.success[all_idx], train.robustness[all_idx], args.graded_floor)
        t = target.reshape(-1)
        if paired:
            logits, features, distill = noise_free_terms(net, teacher, patches, noise_free, poses)
            terms = {"features": (args.noise_free_features, features), "distill": (args.noise_free_distill, distill)}
        else:
            logits, terms = net.forward_many(patches, poses), {}
        loss = loss_fn(logits.reshape(-1, 2), torch.stack([1 - t, t], dim=1))
        for weight, term in terms.values():
            loss = loss + weight * term
        opt.zero_grad()
        loss.backward()
        opt.step()
        rec = {"step": step, "loss": float(loss.detach()), "lr": lr, "seconds": time.time() - started}
        rec.update({f"noise_free_{k}": float(term.detach()) for k, (_, term) in terms.items()})
        if step % args.val_every == 0 or step == last:
            prob = evaluate(net, val, val_idx)
            rec["val"] = metrics(prob, val_truth, 0.5)
            rec["val_0.9"] = metrics(prob, val_truth, 0.9)
            if len(centred_idx):
                rec["val_centred_balanced"] = balanced(evaluate(net, val, centred_idx), centred_truth, 0.5)
            print(f"step {step}: loss {float(loss.detach()):.4f} val {rec['val']} at 0.9 {rec['val_0.9']} "
                  f"centred balanced accuracy {rec.get('val_centred_balanced')} ({rec['seconds']:.0f} s)", flush=True)
        log.write(json.dumps(rec) + "\n")
        log.flush()
        history.append(rec)
        if args.checkpoint_every and step % args.checkpoint_every == 0 and step != last:
            write_checkpoint(net, opt, gen, args.out.with_suffix(".ckpt.pt"), history_before + history)
    elapsed = time.time() - started

    net.eval()
    onnx_path = args.out.with_suffix(".onnx")
    export_onnx(net, onnx_path, channels)
    save_checkpoint(net, args.out.with_suffix(".pt"))
    prob = evaluate(net, val, val_idx)
    final = {f"{t}": metrics(prob, val_truth, t) for t in (0.5, 0.7, 0.9)}
    if len(centred_idx):
        final["centred_balanced_accuracy_0.5"] = balanced(evaluate(net, val, centred_idx), centred_truth, 0.5)
    card = {
        "name": args.out.name,
        "file": onnx_path.name,
        "channels": args.channels.split(","),
        "inputs": {
            "patches": "float32 [P, C, 224, 224]: C = channels in order, each normalised per patch to [0, 255]",
            "poses": "float32 [P, N, 3]: x, y in patch pixels (0..223, pixel centres), theta radians (closing axis)",
        },
        "outputs": {"success": "float32 [P, N]: success probability"},
        "input_size": 224,
        "normalisation": index["normalisation"],
        "depth_normalisation": index.get("depth_normalisation", "min-max"),
        "pose_encoding": "inside the model: x/224 - 0.5, y/224 - 0.5, cos 2theta, sin 2theta, and 49 Gaussian bumps b_k(x, y) on a 7x7 grid (sigma 32 px) with b_k, b_k cos 2theta, b_k sin 2theta",
        "architecture": {"trunk_widths": net.widths, "hidden": net.hidden, "spec": "SPEC §6",
                         "local_features": (f"the trunk's last map (14 x 14 cells) read at {', '.join(f'+-{d:g}' if d else '0' for d in LOCAL_OFFSETS)} "
                                            "patch pixels along the closing axis (Gaussian weights, sigma one cell), "
                                            "the +- pairs averaged, into fc1's per-pose part") if net.local else None},
        "gripper": index["gripper"],
        "patch_sizing": "side = fx * 2 * stroke / z at the pose centre (SPEC §5), fx from the scene",
        "data": {
            "dataset": ", ".join(str(d) for d in args.data),
            "data_weight": args.data_weight,
            "train_scenes": len(index["train"]["scenes"]),
            "val_scenes": len(val_index["val"]["scenes"]),
            "train_patches": index["train"]["patches"],
            "val_patches": val_index["val"]["patches"],
            "val_dataset": ", ".join(str(d) for d in args.val_data) if args.val_data else None,
            "dataset_seed": index["seed"] if len(args.data) == 1 else [read_index(d)["seed"] for d in args.data],
            "label_rule": index.get("label_rule", "spec5"),
            "tolerance": index.get("tolerance"),
            "selection": index.get("selection"),
        },
        "training": {
            "seed": args.seed,
            "steps": last,
            "resumed": ("continued at step %d from a checkpoint (Adam state %s, random state %s)%s"
                        % (first_step, "restored" if resumed_adam else "restarted",
                           "restored" if resumed_rng else "restarted at the seed",
                           ", a Depth model given an IR channel at zero weight (GraspNet.with_ir)" if gained_ir else "")
                        + (", widened from %s" % widened_from if widened else ""))
            if args.resume else None,
            "batch": args.batch,
            "optimiser": f"Adam lr {args.lr} with cosine decay to {args.lr_min}, betas 0.9/0.999, eps 1e-8",
            "loss": f"cross-entropy, positive class weight {args.pos_weight}"
            + (f"; a positive's target {args.graded_floor} + {1 - args.graded_floor:.2g} * min(1, robustness / "
               f"{GRADED_FULL}), its exact robustness (pose_robustness.npy)" if args.graded_floor > 0 else "")
            + (f"; plus {args.noise_free_features:g} x the trunk maps' squared difference (relative to the teacher's "
               f"mean square) and {args.noise_free_distill:g} x the cross-entropy against the pose probabilities of "
               f"a frozen teacher ({args.teacher.name}) shown the noise-free depth of the same patches" if paired else ""),
            "sampler": f"coin flip per sample for the class, {VIEW_MOVES[args.views][1]}; "
            f"{args.extra_poses} further coin-flip poses of each sampled patch share its trunk run; "
            f"{args.centred_share:.0%} of each batch from the poses of centred patches (where the export has them); "
            + (f"{args.proposed_share:.0%} from the proposed patches' poses (positive on the sensor depth), balanced "
               "by class; " if args.proposed_share > 0 else "")
            + (f"{args.hard_share:.0%} of the negatives drawn from the hard negatives" if args.hard_share is not None
               else "negatives drawn uniformly (hard negatives in the export's proportion)")
            + (f"; the IR of {args.ir_augment:.0%} of each batch given another look (augment_ir: exposure curve, "
               "shading, noise, projector dots; a tenth of them no IR)" if args.ir_augment > 0 and args.channels == "ir,depth"
               else "")
            + (f"; the depth of {args.dark_dropout:.0%} of each batch"
               + (f" (of exports {args.dark_dropout_on})" if args.dark_dropout_on is not None else "")
               + " without its dark surfaces (augment_dark_dropout: "
               "no reading where the IR's local brightness falls below 15-70 of 255, re-referenced where the centre is lost)"
               + ("; the IR read for it only, the network given the depth" if ir_for_dropout else "")
               if args.dark_dropout > 0 else "")
            + (f"; the depth steps of {args.edge_spread:.0%} of each batch spread as a matcher's windows spread them "
               "(augment_edge_spread: a grey dilation or erosion of 4-16 patch pixels, re-referenced at the centre)"
               if args.edge_spread > 0 else ""),
            "seconds": round(elapsed, 1),
            "machine": f"{platform.processor() or platform.machine()}, {args.threads} torch thread(s), CPU",
            "torch": torch.__version__,
        },
        "metrics_val_poses": final,
    }
    # A finished run resumed (NAME.pt beside its card NAME.json) hands its phases on.
    earlier_card = args.resume.with_suffix(".json") if args.resume else None
    if earlier_card is not None and not args.resume.name.endswith(".ckpt.pt") and earlier_card.exists():
        card["earlier_phases"] = phases(json.loads(earlier_card.read_text()))
    args.out.with_suffix(".json").write_text(json.dumps(card, indent=2) + "\n")
    print(json.dumps(final))


def write_checkpoint(net, opt, gen, path: Path, history) -> None:
    """Weights, Adam state, the random state (the sampler's and torch's) and the log so far, each written to a
    temporary file and renamed, so that a run killed mid-write leaves the previous checkpoint whole."""
    was_training = net.training
    for target, write in [
        (path, lambda p: save_checkpoint(net, p)),
        (path.with_suffix(".opt.pt"), lambda p: torch.save(opt.state_dict(), p)),
        (path.with_suffix(".rng.pt"), lambda p: torch.save({"sampler": gen.get_state(), "torch": torch.get_rng_state()}, p)),
        (path.with_suffix(".log.jsonl"), lambda p: Path(p).write_text("".join(json.dumps(r) + "\n" for r in history))),
    ]:
        tmp = target.with_name(target.name + ".tmp")
        write(tmp)
        tmp.replace(target)
    net.train(was_training)


if __name__ == "__main__":
    main()
