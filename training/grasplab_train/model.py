"""The SPEC §6 network and its served form.

Trunk: conv 5x5 stride 2 -> max-pool 2; conv 3x3 -> max-pool 2; 3 x conv 3x3 -> max-pool 2;
batch-norm + ReLU after every conv. Flatten, concatenate the encoded pose, 3 fully connected
layers (batch-norm + ReLU, dropout 0.5 before the last), 2 outputs [failure, success].

The served model (`ServedModel`) takes `patches [P, C, 224, 224]` (values in [0, 255]) and
`poses [P, N, 3]` (x, y in patch pixels, theta in radians) and returns the success
probability `[P, N]`: the trunk runs once per patch, and the first fully connected layer,
linear in [features; pose], is split into a per-patch and a per-pose part (thesis 3.8);
batch-norms are folded into the layers before them and the softmax becomes one sigmoid.

With `local=True` the per-pose part also reads the trunk's last map along the pose's closing axis
(`local_features`): the flattened map alone lets fc1 only add a pose term to a patch term, so a
pose away from the patch centre is judged by coarse bumps; reading the map where the jaws close
ties the pose to what lies under it. The trunk still runs once per patch.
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
# Local features (`local=True`): the trunk's last map read at points along the closing axis, in patch
# pixels from the pose: its centre, halfway to a jaw, and the jaws (a patch is sized so that the stroke
# spans half its side, SPEC §5). Each point is a Gaussian-weighted mean of the map's cells, sigma one cell.
# Each distance d > 0 is read at +d and -d and the two averaged, so theta and theta + pi agree.
LOCAL_OFFSETS = (0.0, 28.0, 56.0)


# The trunk's last map is 14 x 14 cells (four halvings of the input). `local_weights` takes it as this
# constant, not from the map's shape: read from the map, the cell centres would depend on the patch, and the
# split served graph would compute every pose's weights again for each patch instead of once per request.
MAP_SIDE = INPUT_SIZE // 16


def local_weights(poses: torch.Tensor) -> list:
    """Cell weights [B, MAP_SIDE ** 2, K] for poses [B, K, 3], one tensor per group of LOCAL_OFFSETS (the
    centre, the halfway pair, the jaw pair): each point's Gaussian weights sum to 1 over the cells, a pair's
    are averaged.

    A Gaussian over the cells is the outer product of one along the rows and one along the columns, so each
    point costs one exp per row and one per column (28) instead of one per cell (196). Cells run down (row-major, as the
    flattened map) and poses across, so that reading the map is one plain matrix product per group with the
    map's channels as its short side (the shape tract multiplies fastest).
    """
    side = MAP_SIDE
    x, y, t = poses[:, None, :, 0], poses[:, None, :, 1], poses[:, None, :, 2]  # [B, 1, K]
    c, s = torch.cos(t), torch.sin(t)
    cell = INPUT_SIZE / side
    centres = ((torch.arange(side, dtype=poses.dtype) + 0.5) * cell).unsqueeze(-1)  # [S, 1]

    def along(v: torch.Tensor) -> torch.Tensor:
        d = v - centres  # [B, S, K]
        return torch.exp(d * d * (-0.5 / (cell * cell)))

    def point(d: float) -> torch.Tensor:
        gx, gy = along(x + d * c), along(y + d * s)
        # The normalisation divides the short factor, not the S*S product.
        gx = gx / (gy.sum(dim=1, keepdim=True) * gx.sum(dim=1, keepdim=True) + 1e-6)
        return (gy.unsqueeze(2) * gx.unsqueeze(1)).flatten(1, 2)  # [B, S*S, K]: row i, column j at i * S + j

    return [point(d) if d == 0 else 0.5 * (point(d) + point(-d)) for d in LOCAL_OFFSETS]


def local_features(fmap: torch.Tensor, poses: torch.Tensor) -> torch.Tensor:
    """The map [B, C, S, S] read along each pose's axis: poses [B, K, 3] -> [B, 3 C, K] (centre, halfway, jaws)."""
    channels = fmap.flatten(2)  # [B, C, S*S]
    return torch.cat([torch.matmul(channels, w) for w in local_weights(poses)], dim=1)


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


# The network's size unless told otherwise: the trunk's five convolutions' channels and the hidden layers' units.
DEFAULT_WIDTHS = (8, 16, 16, 16, 16)
DEFAULT_HIDDEN = 64
# The trunk's convolutions, as indices into `GraspNet.trunk` (each a conv_block: conv, batch-norm, ReLU).
TRUNK_CONVS = (0, 2, 4, 5, 6)


class GraspNet(nn.Module):
    """The classifier as trained: one pose per patch."""

    def __init__(self, channels: int, widths=DEFAULT_WIDTHS, hidden: int = DEFAULT_HIDDEN, local: bool = False):
        super().__init__()
        c1, c2, c3, c4, c5 = widths
        self.channels = channels
        self.local = local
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
        self.features = c5 * MAP_SIDE * MAP_SIDE
        self.local_width = len(LOCAL_OFFSETS) * c5 if local else 0
        # Inputs: [flattened map; encoded pose; local features], the per-pose part after the map.
        self.fc1 = nn.Linear(self.features + POSE_FEATURES + self.local_width, hidden)
        self.bn1 = nn.BatchNorm1d(hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        self.bn2 = nn.BatchNorm1d(hidden)
        self.drop = nn.Dropout(0.5)
        self.fc3 = nn.Linear(hidden, 2)

    def per_pose(self, fmap: torch.Tensor, poses: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """fc1's per-pose part [B, K, H] for poses [B, K, 3] on the trunk's maps, with fc1's weights `w`."""
        out = encode_pose(poses) @ w[:, self.features : self.features + POSE_FEATURES].T
        if self.local:
            local = w[:, self.features + POSE_FEATURES :] @ local_features(fmap, poses)  # [B, H, K]
            out = out + local.transpose(1, 2)
        return out

    def forward(self, patches: torch.Tensor, poses: torch.Tensor) -> torch.Tensor:
        """Logits [B, 2] for patches [B, C, 224, 224] and poses [B, 3]."""
        return self.forward_many(patches, poses.unsqueeze(1)).squeeze(1)

    def with_local(self) -> "GraspNet":
        """The same network with local features added, computing the same function until trained: their
        columns of fc1 start at zero."""
        net = GraspNet(self.channels, widths=tuple(self.widths), hidden=self.hidden, local=True)
        state = self.state_dict()
        w = torch.zeros_like(net.fc1.weight)
        w[:, : state["fc1.weight"].shape[1]] = state["fc1.weight"]
        state["fc1.weight"] = w
        net.load_state_dict(state)
        return net.train(self.training)

    def with_ir(self) -> "GraspNet":
        """This Depth network as a Depth-IR one (channels "ir,depth": the IR first), computing the same function
        whatever the IR until trained: the first convolution's IR weights start at zero. A Depth-IR run can so
        start from a trained Depth model and learn only what the IR adds."""
        if self.channels != 1:
            raise ValueError(f"with_ir takes a Depth network (1 channel), not {self.channels} channels")
        net = GraspNet(2, widths=tuple(self.widths), hidden=self.hidden, local=self.local)
        state = self.state_dict()
        w = state["trunk.0.0.weight"]
        state["trunk.0.0.weight"] = torch.cat([torch.zeros_like(w), w], dim=1)
        net.load_state_dict(state)
        return net.train(self.training)

    def widened(self, widths, hidden: int) -> "GraspNet":
        """This network with more channels in its convolutions (`widths`, each at least the current one) and more
        units in its hidden layers (`hidden`), computing the same function until trained (as `with_ir` and
        `with_local`): every added unit starts with its own random weights in, but nothing of it reaches the
        units that were there, whose weights from it start at zero (the zero-init form of Net2Net's widening).
        A wider run can so start from a trained network instead of from scratch."""
        widths = [int(w) for w in widths]
        if len(widths) != len(self.widths) or any(n < o for n, o in zip(widths, self.widths)) or hidden < self.hidden:
            raise ValueError(f"widened takes widths and hidden at least the network's ({self.widths}, {self.hidden}), "
                             f"not {widths}, {hidden}")
        net = GraspNet(self.channels, widths=tuple(widths), hidden=hidden, local=self.local)
        old, state = self.state_dict(), net.state_dict()

        def keep(key: str, rows: int, cols=None):
            # The old block of the new (randomly initialised) tensor takes the old weights; `cols` lists the old
            # input columns' places in the new tensor, and the old rows' other columns (the new inputs) start at 0.
            w, o = state[key].clone(), old[key]
            if cols is None:
                w[:rows] = o
            else:
                w[:rows] = 0
                w[:rows, cols] = o
            state[key] = w

        def keep_bn(prefix: str, rows: int):
            for name in ("weight", "bias", "running_mean", "running_var"):
                keep(f"{prefix}.{name}", rows)
            state[f"{prefix}.num_batches_tracked"] = old[f"{prefix}.num_batches_tracked"]

        cin = self.channels
        for i, o in zip(TRUNK_CONVS, self.widths):
            keep(f"trunk.{i}.0.weight", o, torch.arange(cin))
            keep_bn(f"trunk.{i}.1", o)
            cin = o
        # fc1 reads [map (channel-major, MAP_SIDE^2 cells a channel); pose; local (one block of channels a group)].
        c5_old, c5 = self.widths[-1], widths[-1]
        cells = MAP_SIDE * MAP_SIDE
        cols = [torch.arange(c5_old * cells), net.features + torch.arange(POSE_FEATURES)]
        if self.local:
            base = net.features + POSE_FEATURES
            cols += [base + g * c5 + torch.arange(c5_old) for g in range(len(LOCAL_OFFSETS))]
        keep("fc1.weight", self.hidden, torch.cat(cols))
        keep("fc1.bias", self.hidden)
        keep_bn("bn1", self.hidden)
        keep("fc2.weight", self.hidden, torch.arange(self.hidden))
        keep("fc2.bias", self.hidden)
        keep_bn("bn2", self.hidden)
        keep("fc3.weight", 2, torch.arange(self.hidden))
        keep("fc3.bias", 2)
        net.load_state_dict(state)
        return net.train(self.training)

    def forward_many(self, patches: torch.Tensor, poses: torch.Tensor) -> torch.Tensor:
        """Logits [B, K, 2] for patches [B, C, 224, 224] and K poses each [B, K, 3]: the trunk once per patch.

        The same function as `forward` on every (patch, pose) pair; batch-norm sees all B*K pairs.
        """
        return self.forward_with_map(patches, poses)[0]

    def forward_with_map(self, patches: torch.Tensor, poses: torch.Tensor):
        """`forward_many`'s logits [B, K, 2] and the trunk's last map [B, C5, 14, 14] they were read from."""
        fmap = self.trunk(patches / 255.0)
        f = fmap.flatten(1)
        w = self.fc1.weight
        per_patch = f @ w[:, : self.features].T + self.fc1.bias  # [B, H]
        per_pose = self.per_pose(fmap, poses, w)  # [B, K, H]
        b, k = poses.shape[0], poses.shape[1]
        z = (per_patch.unsqueeze(1) + per_pose).reshape(b * k, -1)
        h = torch.relu(self.bn1(z))
        h = self.drop(torch.relu(self.bn2(self.fc2(h))))
        return self.fc3(h).reshape(b, k, 2), fmap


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
        fmap = net.trunk(patches / 255.0)
        f = fmap.flatten(1)  # [P, F]
        s1, b1 = _bn_affine(net.bn1)
        w1 = net.fc1.weight * s1.unsqueeze(1)  # [H, F + pose features (+ local features)]
        per_patch = f @ w1[:, : net.features].T + (net.fc1.bias * s1 + b1)  # [P, H]
        per_pose = net.per_pose(fmap, poses, w1)  # [P, N, H]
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


def flip_rows(patches: torch.Tensor, poses: torch.Tensor):
    """Mirrors patches [B, C, H, W] top to bottom and their poses [B, 3] alike: pixel (x, y) to (x, H-1-y), a
    direction theta to -theta (mod pi).

    Unlike a quarter or half turn this keeps the image's rows as rows and its left as left, so what a stereo
    sensor does along its baseline (the image's x: shadows on the side away from the second imager, a matcher's
    windows fattening along the rows) stays on the side and axis it has in a served patch, which is never turned.
    """
    x, y, t = poses[:, 0], poses[:, 1], poses[:, 2]
    last = patches.shape[-2] - 1
    return torch.flip(patches, dims=(2,)), torch.stack([x, last - y, torch.remainder(-t, math.pi)], dim=1)


def save_checkpoint(net: GraspNet, path) -> None:
    """Weights and shape of a network, for reloading in PyTorch."""
    torch.save({"channels": net.channels, "widths": net.widths, "hidden": net.hidden, "local": net.local,
                "state": net.state_dict()}, path)


def load_checkpoint(path) -> GraspNet:
    ck = torch.load(path, weights_only=True)
    net = GraspNet(ck["channels"], widths=tuple(ck["widths"]), hidden=ck["hidden"], local=ck.get("local", False))
    net.load_state_dict(ck["state"])
    return net.eval()
