"""Reading a `grasplab dataset` export (see src/dataset.rs for the format)."""

import json
from pathlib import Path

import numpy as np
import torch

CHANNELS = {"ir,depth": [0, 1], "depth": [1]}
# pose_kind of a hard negative drawn beside a positive (src/dataset.rs, PoseKind::Hard).
HARD = 3
# patch_class of a patch sized and centred on one pose as /classify cuts it (src/dataset.rs, Origin::Centred).
CENTRED = 3
# pose_kind of a proposed patch's pose: positive under SPEC §3 on the sensor depth (src/dataset.rs, PoseKind::Proposed).
PROPOSED = 5
# Each patch's depth channel cut from the noise-free depth (src/dataset.rs, NOISE_FREE_FILE).
NOISE_FREE = "patches_noise_free.npy"


def _roots(root) -> list[Path]:
    return [Path(r) for r in root] if isinstance(root, (list, tuple)) else [Path(root)]


def _patches(dirs: list[Path], channels: list[int]) -> np.ndarray:
    """Every export's patches of the chosen channels in one array, read through a memory map so that each byte
    is copied once (two 6 GB exports fit in memory beside each other, not twice over)."""
    maps = [np.load(d / "patches.npy", mmap_mode="r") for d in dirs]
    out = np.empty((sum(len(m) for m in maps), len(channels)) + maps[0].shape[2:], dtype=maps[0].dtype)
    at = 0
    for m in maps:
        for i in range(0, len(m), 4096):
            chunk = m[i : i + 4096][:, channels]
            out[at : at + len(chunk)] = chunk
            at += len(chunk)
    return out


def check_weights(weights: list[int] | None, exports: int) -> None:
    """Raises ValueError unless `weights` is None or one whole number >= 1 for each of `exports` exports."""
    if weights is not None and (len(weights) != exports or any(w < 1 for w in weights)):
        raise ValueError(f"weights {weights} must be one whole number >= 1 for each of the {exports} exports")


class Split:
    """One split (train/ or val/) held in memory as tensors; given several exports, their splits one after
    another (poses keep pointing at their own patches).

    `weights` (one whole number per export, default all 1) is how often each export's poses stand in the pools
    that `balanced_batch` draws from: an export of weight 2 is drawn twice as often as its size alone would
    have it, without a second copy of its patches. `positive` and `negative` stay each pose once (what
    `more_poses` and the counts read); the weighted pools are the `draw_*` ones."""

    def __init__(self, root: Path | list[Path], name: str, channels: str, weights: list[int] | None = None,
                 noise_free: bool = False):
        dirs = [r / name for r in _roots(root)]
        check_weights(weights, len(dirs))
        self.patches = torch.from_numpy(_patches(dirs, CHANNELS[channels]))
        # Each patch's depth channel cut from the noise-free depth (grasplab dataset --noise-free-pairs), read
        # through memory maps when asked for: `noise_free_depth` gathers a batch's.
        self.noise_free_maps = None
        if noise_free:
            missing = [d for d in dirs if not (d / NOISE_FREE).exists()]
            if missing:
                raise ValueError(f"{missing[0]} has no {NOISE_FREE}: export it with grasplab dataset --noise-free-pairs")
            self.noise_free_maps = [np.load(d / NOISE_FREE, mmap_mode="r") for d in dirs]
            self.noise_free_start = np.cumsum([0] + [len(m) for m in self.noise_free_maps])
            if self.noise_free_start[-1] != len(self.patches):
                raise ValueError(f"{NOISE_FREE} holds {self.noise_free_start[-1]} patches, patches.npy {len(self.patches)}")
        poses, pose_patch, success, robustness, kind, patch_class = [], [], [], [], [], []
        for d in dirs:
            own_success = np.load(d / "pose_success.npy")
            own_patch = np.load(d / "pose_patch.npy")
            # Poses point at patches: offset by the patches of the exports before this one.
            pose_patch.append(own_patch + own_patch.dtype.type(sum(len(c) for c in patch_class)))
            patch_class.append(np.load(d / "patch_class.npy"))
            poses.append(np.load(d / "poses.npy"))
            success.append(own_success)
            # Exact robustness per pose (exports before pose_robustness.npy: the class itself).
            robust_path = d / "pose_robustness.npy"
            robustness.append(np.load(robust_path) if robust_path.exists() else own_success.astype(np.float32))
            # How each pose was drawn (exports before pose_kind.npy: all "label grid"); 3 = a hard negative
            # beside a SPEC §3 positive (within 6 px, 30°).
            kind_path = d / "pose_kind.npy"
            kind.append(np.load(kind_path) if kind_path.exists() else np.zeros(len(own_success), dtype=np.uint8))
        # Which export (by its place in `root`) each patch came from.
        self.patch_source = torch.from_numpy(np.concatenate([np.full(len(c), k, dtype=np.int64)
                                                             for k, c in enumerate(patch_class)]))
        self.poses = torch.from_numpy(np.concatenate(poses))
        self.pose_patch = torch.from_numpy(np.concatenate(pose_patch))
        self.success = torch.from_numpy(np.concatenate(success).astype(np.int64))
        self.patch_class = np.concatenate(patch_class)
        self.robustness = torch.from_numpy(np.concatenate(robustness).astype(np.float32))
        self.positive = torch.nonzero(self.success == 1).flatten()
        self.negative = torch.nonzero(self.success == 0).flatten()
        self.kind = torch.from_numpy(np.concatenate(kind).astype(np.int64))
        self.hard = torch.nonzero((self.success == 0) & (self.kind == HARD)).flatten()
        # Poses of centred patches, by class, for batches that mix them in at a chosen share. A proposed patch
        # (its first pose of kind PROPOSED) is cut as a centred one but around a pose positive on the sensor
        # depth: it is drawn at --proposed-share, not here.
        first = torch.ones_like(self.pose_patch, dtype=torch.bool)
        first[1:] = self.pose_patch[1:] != self.pose_patch[:-1]
        proposed_patch = torch.zeros(len(self.patch_class), dtype=torch.bool)
        proposed_patch[self.pose_patch[first & (self.kind == PROPOSED)]] = True
        centred = (torch.from_numpy(self.patch_class == CENTRED) & ~proposed_patch)[self.pose_patch]
        self.centred_positive = torch.nonzero(centred & (self.success == 1)).flatten()
        self.centred_negative = torch.nonzero(centred & (self.success == 0)).flatten()
        # The first pose of each centred patch: the one it was cut for, drawn as SPEC §9's balanced
        # accuracy draws its poses.
        self.centred_first = torch.nonzero(centred & first).flatten()
        # The poses proposed by the processor on the sensor depth (what detection asks about), by class.
        proposed = self.kind == PROPOSED
        self.proposed_positive = torch.nonzero(proposed & (self.success == 1)).flatten()
        self.proposed_negative = torch.nonzero(proposed & (self.success == 0)).flatten()
        # Per patch, where its positive / negative poses sit in `positive` / `negative` (both sorted by pose,
        # and poses are stored patch by patch), for drawing more poses of the same patch.
        n = len(self.patches)
        grid = torch.arange(n + 1)
        self.pos_start = torch.searchsorted(self.pose_patch[self.positive].contiguous(), grid)
        self.neg_start = torch.searchsorted(self.pose_patch[self.negative].contiguous(), grid)
        # The pools balanced_batch draws from, each pose repeated by its export's weight (unweighted: the
        # pools themselves, with no per-pose gather).
        if weights is None or max(weights) == 1:
            def weighted(pool: torch.Tensor) -> torch.Tensor:
                return pool
        else:
            repeats = torch.tensor(weights)[self.patch_source[self.pose_patch]]

            def weighted(pool: torch.Tensor) -> torch.Tensor:
                return pool.repeat_interleave(repeats[pool])
        self.draw_positive, self.draw_negative, self.draw_hard = map(weighted, (self.positive, self.negative, self.hard))
        self.draw_centred_positive, self.draw_centred_negative = map(weighted, (self.centred_positive, self.centred_negative))
        self.draw_proposed_positive, self.draw_proposed_negative = map(weighted, (self.proposed_positive, self.proposed_negative))

    def __len__(self):
        return len(self.success)

    def summary(self) -> str:
        """Pose counts: positives, negatives and the hard share of the negatives."""
        n_neg = max(1, len(self.negative))
        return (f"{len(self.patches)} patches, {len(self)} poses: {len(self.positive)} positive, {len(self.negative)} negative "
                f"({len(self.hard) / n_neg:.0%} of them hard negatives); {len(self.centred_first)} centred patches")

    def noise_free_depth(self, patch: torch.Tensor) -> torch.Tensor:
        """The noise-free depth channels [B, 1, 224, 224] (uint8) of patch indices [B] (needs `noise_free`)."""
        rows = patch.numpy()
        out = np.empty((len(rows),) + self.noise_free_maps[0].shape[1:], dtype=np.uint8)
        export = np.searchsorted(self.noise_free_start, rows, side="right") - 1
        for k, m in enumerate(self.noise_free_maps):
            sel = np.nonzero(export == k)[0]
            if len(sel):
                local = rows[sel] - self.noise_free_start[k]
                order = np.argsort(local)  # sorted reads of the memory map
                out[sel[order]] = m[local[order]]
        return torch.from_numpy(out).unsqueeze(1)

    def gather(self, idx: torch.Tensor):
        """Patches (float, [0, 255]), poses and targets of pose indices."""
        return self.patches[self.pose_patch[idx]].float(), self.poses[idx], self.success[idx]


    def more_poses(self, patch: torch.Tensor, k: int, gen: torch.Generator) -> torch.Tensor:
        """`k` further pose indices for each patch index in `patch` ([B] -> [B, k]), each class by a coin flip.

        A patch without poses of the drawn class (a negative label's patch has no positive pose) gives one of
        the other class instead.
        """
        b = len(patch)
        coin = torch.rand(b, k, generator=gen) < 0.5
        u = torch.rand(b, k, generator=gen)
        p0, p1 = self.pos_start[patch].unsqueeze(1), self.pos_start[patch + 1].unsqueeze(1)
        n0, n1 = self.neg_start[patch].unsqueeze(1), self.neg_start[patch + 1].unsqueeze(1)
        has_pos, has_neg = p1 > p0, n1 > n0
        want_pos = (coin & has_pos) | ~has_neg
        pos_i = (p0 + (u * (p1 - p0)).long()).clamp(max=max(0, len(self.positive) - 1))
        neg_i = (n0 + (u * (n1 - n0)).long()).clamp(max=max(0, len(self.negative) - 1))
        pos = self.positive[pos_i] if len(self.positive) else torch.zeros_like(pos_i)
        neg = self.negative[neg_i] if len(self.negative) else torch.zeros_like(neg_i)
        return torch.where(want_pos, pos, neg)


def read_index(root: Path | list[Path]) -> dict:
    """The export's index.json; of several exports, the first's, with the scene and patch counts summed (they
    must agree on channels, normalisation and gripper, or their patches would mean different things)."""
    indices = [json.loads((r / "index.json").read_text()) for r in _roots(root)]
    first = dict(indices[0])
    for other in indices[1:]:
        for key in ("channels", "normalisation", "depth_normalisation", "gripper"):
            if other.get(key) != first.get(key):
                raise ValueError(f"the exports differ in {key!r}: {first.get(key)!r} against {other.get(key)!r}")
    for split in ("train", "val"):
        first[split] = dict(first[split])
        first[split]["scenes"] = [s for i in indices for s in i[split]["scenes"]]
        first[split]["patches"] = sum(i[split]["patches"] for i in indices)
    return first


def _coin_flip_draw(positive: torch.Tensor, negative: torch.Tensor, n: int, gen: torch.Generator) -> torch.Tensor:
    """`n` pose indices, each class by a coin flip, then a uniform pose of that class from its pool."""
    n_pos = int((torch.rand(n, generator=gen) < 0.5).sum())
    pos = positive[torch.randint(len(positive), (n_pos,), generator=gen)]
    neg = negative[torch.randint(len(negative), (n - n_pos,), generator=gen)]
    return torch.cat([pos, neg])


def balanced_batch(split: Split, size: int, gen: torch.Generator, hard_share: float | None = None,
                   centred_share: float = 0.0, proposed_share: float = 0.0) -> torch.Tensor:
    """The thesis's sampler: a coin flip per sample picks the class, then a random pose of it.

    With `hard_share`, that share of the negatives is drawn from the hard negatives (where the export has any);
    without, negatives are drawn uniformly, so hard ones come in the export's own proportion. With
    `centred_share` (and centred patches in the export), that share of the batch is drawn the same way from the
    poses of centred patches only, and with `proposed_share` a share from the proposed poses (`PROPOSED`).
    Every pool is the split's weighted one (`Split`'s `weights`).
    """
    n_prop = (int(round(size * proposed_share))
              if len(split.draw_proposed_positive) and len(split.draw_proposed_negative) else 0)
    if n_prop:
        drawn = _coin_flip_draw(split.draw_proposed_positive, split.draw_proposed_negative, n_prop, gen)
        rest = balanced_batch(split, size - n_prop, gen, hard_share, centred_share * size / max(1, size - n_prop))
        return torch.cat([drawn, rest])
    n_centred = int(round(size * centred_share)) if len(split.draw_centred_positive) and len(split.draw_centred_negative) else 0
    if n_centred:
        drawn = _coin_flip_draw(split.draw_centred_positive, split.draw_centred_negative, n_centred, gen)
        return torch.cat([drawn, balanced_batch(split, size - n_centred, gen, hard_share)])
    coin = torch.rand(size, generator=gen) < 0.5
    n_pos = int(coin.sum())
    pos = split.draw_positive[torch.randint(len(split.draw_positive), (n_pos,), generator=gen)]
    n_neg = size - n_pos
    n_hard = int(round(n_neg * hard_share)) if hard_share is not None and len(split.draw_hard) else 0
    hard = split.draw_hard[torch.randint(len(split.draw_hard), (n_hard,), generator=gen)] if n_hard else split.draw_hard[:0]
    neg = split.draw_negative[torch.randint(len(split.draw_negative), (n_neg - n_hard,), generator=gen)]
    return torch.cat([pos, hard, neg])


def centred_poses(split: Split, count: int) -> torch.Tensor:
    """`count` of the centred patches' own poses (the question `/classify` asks), always the same draw for a
    split: what a training run validates on (`val_centred_balanced`) and what `fit` takes apart."""
    order = torch.randperm(len(split.centred_first), generator=torch.Generator().manual_seed(98))
    return split.centred_first[order[:count]]
