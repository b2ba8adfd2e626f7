"""The score ensemble (grasplab_train.ensemble) through tract: the joined graph scores the mean of its members.

Joins the shipped models in ../models and runs all three through the `grasplab` binary's `score-npy`
(env GRASPLAB_BIN, default ../target/debug/grasplab), as the server would.
"""

import json
from pathlib import Path

import numpy as np
import onnx
import pytest

from grasplab_bin import ROOT, run
from grasplab_train import ensemble

MODELS = ROOT / "models"


def scores(model: Path, patches: Path, poses: Path, out: Path) -> np.ndarray:
    run("score-npy", "--model", model, "--patches", patches, "--poses", poses, "--out", out)
    return np.load(out)


def test_joined_models_score_the_mean_of_their_members(tmp_path):
    ir_depth, depth = MODELS / "grasp-ir-depth.onnx", MODELS / "grasp-depth.onnx"
    model, card = ensemble.join([ir_depth, depth], "joined")
    onnx.save(model, str(tmp_path / "joined.onnx"))
    (tmp_path / "joined.json").write_text(json.dumps(card))
    assert card["channels"] == ["ir", "depth"] and card["members"] == ["grasp-ir-depth", "grasp-depth"]

    rng = np.random.default_rng(3)
    # a raised bar across the patch on a flat floor, IR brighter on it, so both members score something
    patches = np.full((2, 2, 224, 224), 128.0, np.float32)
    patches[:, 1, 100:124, :] = 200.0
    patches[:, 0] = rng.uniform(40, 80, (2, 224, 224))
    patches[:, 0, 100:124, :] += 120.0
    poses = np.stack([rng.uniform(60, 164, (2, 30)), rng.uniform(60, 164, (2, 30)), rng.uniform(0, np.pi, (2, 30))],
                     -1).astype(np.float32)
    np.save(tmp_path / "patches.npy", patches)
    np.save(tmp_path / "depth.npy", patches[:, 1:])
    np.save(tmp_path / "poses.npy", poses)

    a = scores(ir_depth, tmp_path / "patches.npy", tmp_path / "poses.npy", tmp_path / "a.npy")
    b = scores(depth, tmp_path / "depth.npy", tmp_path / "poses.npy", tmp_path / "b.npy")
    joined = scores(tmp_path / "joined.onnx", tmp_path / "patches.npy", tmp_path / "poses.npy", tmp_path / "j.npy")
    assert joined.shape == (2, 30)
    assert np.max(np.abs(joined - (a + b) / 2)) < 1e-5
    # the members differ, so the mean is neither of them: the depth plane went to the Depth member
    assert np.max(np.abs(a - b)) > 1e-3


def test_a_member_reading_a_channel_the_first_lacks_is_refused():
    with pytest.raises(ValueError, match="channels"):
        ensemble.join([MODELS / "grasp-depth.onnx", MODELS / "grasp-ir-depth.onnx"], "bad")
