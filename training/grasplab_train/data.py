"""Reading a `grasplab dataset` export (see src/dataset.rs for the format)."""

import json
from pathlib import Path

import numpy as np
import torch

CHANNELS = {"ir,depth": [0, 1], "depth": [1]}


class Split:
    """One split (train/ or val/) held in memory as tensors."""

    def __init__(self, root: Path, name: str, channels: str):
        d = Path(root) / name
        self.patches = torch.from_numpy(np.ascontiguousarray(np.load(d / "patches.npy")[:, CHANNELS[channels]]))
        self.poses = torch.from_numpy(np.load(d / "poses.npy"))
        self.pose_patch = torch.from_numpy(np.load(d / "pose_patch.npy"))
        self.success = torch.from_numpy(np.load(d / "pose_success.npy").astype(np.int64))
        self.patch_class = np.load(d / "patch_class.npy")
        self.positive = torch.nonzero(self.success == 1).flatten()
        self.negative = torch.nonzero(self.success == 0).flatten()

    def __len__(self):
        return len(self.success)

    def gather(self, idx: torch.Tensor):
        """Patches (float, [0, 255]), poses and targets of pose indices."""
        return self.patches[self.pose_patch[idx]].float(), self.poses[idx], self.success[idx]


def read_index(root: Path) -> dict:
    return json.loads((Path(root) / "index.json").read_text())


def balanced_batch(split: Split, size: int, gen: torch.Generator) -> torch.Tensor:
    """The thesis's sampler: a coin flip per sample picks the class, then a random pose of it."""
    coin = torch.rand(size, generator=gen) < 0.5
    n_pos = int(coin.sum())
    pos = split.positive[torch.randint(len(split.positive), (n_pos,), generator=gen)]
    neg = split.negative[torch.randint(len(split.negative), (size - n_pos,), generator=gen)]
    return torch.cat([pos, neg])
