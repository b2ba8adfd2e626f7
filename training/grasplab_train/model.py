"""The SPEC §6 network and its served form.

Trunk: conv 5x5 stride 2 -> max-pool 2; conv 3x3 -> max-pool 2; 3 x conv 3x3 -> max-pool 2;
batch-norm + ReLU after every conv. Flatten, concatenate the encoded pose, 3 fully connected
layers (batch-norm + ReLU, dropout 0.5 before the last), 2 outputs [failure, success].

The served model (`ServedModel`) takes `patches [P, C, 224, 224]` (values in [0, 255]) and
`poses [P, N, 3]` (x, y in patch pixels, theta in radians) and returns the success
probability `[P, N]`: the trunk runs once per patch, and the first fully connected layer,
linear in [features; pose], is split into a per-patch and a per-pose part (thesis 3.8);
batch-norms are folded into the layers before them and the softmax becomes one sigmoid.
"""

import math

import torch
from torch import nn

INPUT_SIZE = 224
# A 7x7 grid of Gaussian bumps over the patch: lets the (linear) first layer prefer
# different grasp angles at different places, which a bare (x, y) cannot.
GRID = 7
SIGMA = INPUT_SIZE / GRID
POSE_FEATURES = 4 + 3 * GRID * GRID


def encode_pose(poses: torch.Tensor) -> torch.Tensor:
    """(x, y, theta) -> [x', y', cos 2t, sin 2t, b_k, b_k cos 2t, b_k sin 2t for 49 bumps b_k(x, y)].

    Angles enter only as cos 2theta and sin 2theta, so theta and theta + pi agree. Each bump is
    exp(-((x - cx_k)^2 + (y - cy_k)^2) / (2 sigma^2)) over the 7x7 grid of centres, written as one
    exp over 49 centres (not an outer product of two), which keeps the exported graph free of
    shape arithmetic.
    """
    x = poses[..., 0:1]
    y = poses[..., 1:2]
    t = poses[..., 2:3]
    c, s = torch.cos(2 * t), torch.sin(2 * t)
    centres = (torch.arange(GRID, dtype=poses.dtype) + 0.5) * (INPUT_SIZE / GRID)
    cx = centres.repeat(GRID)  # k = row * 7 + col: x varies fastest
    cy = centres.repeat_interleave(GRID)
    dx, dy = x - cx, y - cy  # [..., 49]
    bump = torch.exp((dx * dx + dy * dy) * (-0.5 / (SIGMA * SIGMA)))
    return torch.cat([x / INPUT_SIZE - 0.5, y / INPUT_SIZE - 0.5, c, s, bump, bump * c, bump * s], dim=-1)


def conv_block(cin: int, cout: int, k: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, bias=False), nn.BatchNorm2d(cout), nn.ReLU())


class GraspNet(nn.Module):
    """The classifier as trained: one pose per patch."""

    def __init__(self, channels: int, widths=(8, 16, 16, 16, 16), hidden: int = 64):
        super().__init__()
        c1, c2, c3, c4, c5 = widths
        self.channels = channels
        self.widths = list(widths)
        self.hidden = hidden
        self.trunk = nn.Sequential(
            conv_block(channels, c1, 5, stride=2),
            nn.MaxPool2d(2),
            conv_block(c1, c2, 3),
            nn.MaxPool2d(2),
            conv_block(c2, c3, 3),
            conv_block(c3, c4, 3),
            conv_block(c4, c5, 3),
            nn.MaxPool2d(2),
        )
        side = INPUT_SIZE // 2 // 2 // 2 // 2
        self.features = c5 * side * side
        self.fc1 = nn.Linear(self.features + POSE_FEATURES, hidden)
        self.bn1 = nn.BatchNorm1d(hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        self.bn2 = nn.BatchNorm1d(hidden)
        self.drop = nn.Dropout(0.5)
        self.fc3 = nn.Linear(hidden, 2)

    def trunk_features(self, patches: torch.Tensor) -> torch.Tensor:
        return self.trunk(patches / 255.0).flatten(1)

    def forward(self, patches: torch.Tensor, poses: torch.Tensor) -> torch.Tensor:
        """Logits [B, 2] for patches [B, C, 224, 224] and poses [B, 3]."""
        f = self.trunk_features(patches)
        h = torch.relu(self.bn1(self.fc1(torch.cat([f, encode_pose(poses)], dim=1))))
        h = self.drop(torch.relu(self.bn2(self.fc2(h))))
        return self.fc3(h)

    def forward_many(self, patches: torch.Tensor, poses: torch.Tensor) -> torch.Tensor:
        """Logits [B, K, 2] for patches [B, C, 224, 224] and K poses each [B, K, 3]: the trunk once per patch.

        The same function as `forward` on every (patch, pose) pair; batch-norm sees all B*K pairs.
        """
        f = self.trunk_features(patches)
        w = self.fc1.weight
        per_patch = f @ w[:, : self.features].T + self.fc1.bias  # [B, H]
        per_pose = encode_pose(poses) @ w[:, self.features :].T  # [B, K, H]
        b, k = poses.shape[0], poses.shape[1]
        z = (per_patch.unsqueeze(1) + per_pose).reshape(b * k, -1)
        h = torch.relu(self.bn1(z))
        h = self.drop(torch.relu(self.bn2(self.fc2(h))))
        return self.fc3(h).reshape(b, k, 2)


def _bn_affine(bn: nn.BatchNorm1d):
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    return scale, bn.bias - bn.running_mean * scale


class ServedModel(nn.Module):
    """patches [P, C, 224, 224], poses [P, N, 3] -> success [P, N]; the trunk once per patch.

    The same function as `GraspNet` in eval mode, in the form that is cheapest to serve: each
    batch-norm is folded into the linear layer before it, and softmax over [failure, success]
    is written as sigmoid(l_success - l_failure), one output instead of two.
    """

    def __init__(self, net: GraspNet):
        super().__init__()
        self.net = net.eval()

    def forward(self, patches: torch.Tensor, poses: torch.Tensor) -> torch.Tensor:
        net = self.net
        f = net.trunk_features(patches)  # [P, F]
        s1, b1 = _bn_affine(net.bn1)
        w1 = net.fc1.weight * s1.unsqueeze(1)  # [H, F + pose features]
        per_patch = f @ w1[:, : net.features].T + (net.fc1.bias * s1 + b1)  # [P, H]
        per_pose = encode_pose(poses) @ w1[:, net.features :].T  # [P, N, H]
        h = torch.relu(per_patch.unsqueeze(1) + per_pose)
        s2, b2 = _bn_affine(net.bn2)
        h = torch.relu(h @ (net.fc2.weight * s2.unsqueeze(1)).T + (net.fc2.bias * s2 + b2))
        w3, c3 = net.fc3.weight[1] - net.fc3.weight[0], net.fc3.bias[1] - net.fc3.bias[0]
        return torch.sigmoid(h @ w3 + c3)


def rotate(patches: torch.Tensor, poses: torch.Tensor, k: int):
    """Rotates patches [B, C, H, W] by k x 90 degrees (torch.rot90 on H, W) and their poses [B, 3] alike.

    rot90 once maps pixel (x, y) to (y, W-1-x) and a direction theta to theta - pi/2.
    """
    k %= 4
    if k == 0:
        return patches, poses
    out = torch.rot90(patches, k, dims=(2, 3))
    x, y, t = poses[:, 0].clone(), poses[:, 1].clone(), poses[:, 2].clone()
    last = patches.shape[-1] - 1
    for _ in range(k):
        x, y = y, last - x
        t = t - math.pi / 2
    t = torch.remainder(t, math.pi)
    return out, torch.stack([x, y, t], dim=1)


def save_checkpoint(net: GraspNet, path) -> None:
    """Weights and shape of a network, for reloading in PyTorch."""
    torch.save({"channels": net.channels, "widths": net.widths, "hidden": net.hidden, "state": net.state_dict()}, path)


def load_checkpoint(path) -> GraspNet:
    ck = torch.load(path, weights_only=True)
    net = GraspNet(ck["channels"], widths=tuple(ck["widths"]), hidden=ck["hidden"])
    net.load_state_dict(ck["state"])
    return net.eval()
