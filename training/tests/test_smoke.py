"""Smoke test: 2 training steps on a tiny exported dataset -> ONNX -> tract gives PyTorch's numbers.

Needs the `grasplab` binary (env GRASPLAB_BIN, default ../target/debug/grasplab) to export the
dataset and to run the ONNX through tract.
"""

import json

import numpy as np
import pytest
import torch

from grasplab_bin import run
from grasplab_train import average, fit, from_onnx, train
from grasplab_train.average import training_batches
from grasplab_train.data import PROPOSED, Split, balanced_batch, read_index
from grasplab_train.model import (GraspNet, ServedModel, flip_rows, load_checkpoint, local_features, rotate,
                                  save_checkpoint)


def small_export(tmp_path):
    """Three small synth scenes rendered, imported and exported (a third held out) into tmp_path / "ds"."""
    run("synth", "--out", tmp_path / "scenes", "--scenes", "3", "--seed", "5", "--width", "320", "--height", "240")
    run("import", tmp_path / "scenes", "--data", tmp_path / "store")
    run("dataset", "--data", tmp_path / "store", "--out", tmp_path / "ds", "--val-fraction", "0.34")
    return tmp_path / "ds"


def test_two_steps_export_and_tract_agree(tmp_path):
    ds = small_export(tmp_path)
    index = json.loads((ds / "index.json").read_text())
    assert index["train"]["patches"] > 0 and index["val"]["patches"] > 0
    # Centred patches (patch_class 3) come with the default export, and the sampler finds them.
    split = Split(ds, "train", "depth")
    assert np.sum(split.patch_class == 3) > 0 and len(split.centred_first) == np.sum(split.patch_class == 3)
    batch = balanced_batch(split, 40, torch.Generator().manual_seed(0), centred_share=0.5)
    assert int(np.sum(split.patch_class[split.pose_patch[batch[:20]].numpy()] == 3)) == 20
    # Each pose's exact robustness comes with it: above 0 where the pose is positive.
    positive = split.success == 1
    assert torch.all((split.robustness > 0) == positive) and torch.any(split.robustness[positive] < 1)
    # Two exports trained on as one: the second's poses still point at its own patches.
    both = Split([ds, ds], "train", "depth")
    n, m = len(split), len(split.patches)
    assert len(both) == 2 * n and len(both.patches) == 2 * m and len(both.centred_first) == 2 * len(split.centred_first)
    assert torch.equal(both.pose_patch[n:], split.pose_patch + m) and torch.equal(both.patches[m:], split.patches)
    assert torch.equal(both.kind[n:], split.kind) and torch.equal(both.robustness[n:], split.robustness)
    assert torch.equal(both.pos_start[m:], split.pos_start + len(split.positive))
    # Weighted: the second export's poses stand three times in the pools drawn from, its patches once.
    weighted = Split([ds, ds], "train", "depth", weights=[1, 3])
    assert len(weighted.patches) == 2 * m and torch.equal(weighted.positive, both.positive)
    assert len(weighted.draw_positive) == 4 * len(split.positive) and len(weighted.draw_hard) == 4 * len(split.hard)
    assert len(weighted.draw_centred_negative) == 4 * len(split.centred_negative)
    drawn = balanced_batch(weighted, 4000, torch.Generator().manual_seed(1), centred_share=0.25)
    second = float((weighted.pose_patch[drawn] >= m).float().mean())
    assert 0.7 < second < 0.8, second
    assert float((both.pose_patch[balanced_batch(both, 4000, torch.Generator().manual_seed(1))] >= m).float().mean()) < 0.55
    with pytest.raises(ValueError):
        Split([ds, ds], "train", "depth", weights=[1])
    twice = read_index([ds, ds])
    assert twice["train"]["patches"] == 2 * index["train"]["patches"]
    assert len(twice["val"]["scenes"]) == 2 * len(index["val"]["scenes"])

    out = tmp_path / "model" / "tiny"
    train.main(["--data", str(ds), "--channels", "ir,depth", "--out", str(out), "--steps", "2",
                "--batch", "16", "--val-every", "1", "--val-poses", "64", "--data-weight", "2"])
    card = json.loads(out.with_suffix(".json").read_text())
    assert card["channels"] == ["ir", "depth"] and card["training"]["steps"] == 2
    assert card["data"]["data_weight"] == [2]
    assert 0.0 <= card["metrics_val_poses"]["centred_balanced_accuracy_0.5"] <= 1.0
    # fit.breakdown reads the run's own figure on the same poses, and takes every one of them apart.
    val = Split(ds, "val", "ir,depth")
    parts = fit.breakdown(load_checkpoint(out.with_suffix(".pt")), val, 64)
    assert parts["balanced"] == pytest.approx(card["metrics_val_poses"]["centred_balanced_accuracy_0.5"])
    counted = sum(p["n"] for p in parts["positives"]) + sum(n["n"] for n in parts["negatives"])
    assert counted == min(64, len(val.centred_first)) and sum(p["n"] for p in parts["positives"]) > 0

    # The same inputs through PyTorch (the served form) and through tract.
    patches = np.load(ds / "train" / "patches.npy")[:3].astype(np.float32)
    rng = np.random.default_rng(0)
    poses = np.stack([rng.uniform(0, 223, (3, 40)), rng.uniform(0, 223, (3, 40)), rng.uniform(0, np.pi, (3, 40))], -1).astype(np.float32)
    np.save(tmp_path / "patches.npy", patches)
    np.save(tmp_path / "poses.npy", poses)
    run("score-npy", "--model", out.with_suffix(".onnx"), "--patches", tmp_path / "patches.npy",
        "--poses", tmp_path / "poses.npy", "--out", tmp_path / "scores.npy")
    tract = np.load(tmp_path / "scores.npy")

    assert tract.shape == (3, 40)
    assert np.all((tract >= 0) & (tract <= 1))
    torch_scores = reference_scores(out.with_suffix(".onnx"), patches, poses)
    assert np.max(np.abs(torch_scores - tract)) < 1e-4

    # A finished run resumed hands its data and training on as the card's earlier phases.
    again = tmp_path / "model" / "again"
    train.main(["--data", str(ds), "--channels", "ir,depth", "--out", str(again), "--steps", "1",
                "--batch", "16", "--val-every", "1", "--val-poses", "64", "--resume", str(out.with_suffix(".pt"))])
    card = json.loads(again.with_suffix(".json").read_text())
    assert [p["training"]["steps"] for p in card["earlier_phases"]] == [2] and card["training"]["steps"] == 3

    # A run killed after a periodic checkpoint resumes from it: weights, Adam state, random state, the log so far.
    small = ["--data", str(ds), "--channels", "depth", "--batch", "16", "--val-every", "10",
             "--val-poses", "64", "--threads", "1"]
    ck = tmp_path / "model" / "ck"
    train.main(small + ["--out", str(ck), "--steps", "3", "--checkpoint-every", "2"])
    ckpt = ck.with_suffix(".ckpt.pt")
    steps = lambda log: [json.loads(line)["step"] for line in log.read_text().splitlines()]
    assert steps(ckpt.with_suffix(".log.jsonl")) == [1, 2] and ckpt.with_suffix(".opt.pt").exists()
    # Its last step, run again from the checkpoint, is the step the uninterrupted run took: the same batch.
    again3 = tmp_path / "model" / "again3"
    train.main(small + ["--out", str(again3), "--steps", "1", "--resume", str(ckpt)])
    loss3 = lambda log: [json.loads(line)["loss"] for line in log.read_text().splitlines()][2]
    assert loss3(again3.with_suffix(".log.jsonl")) == loss3(ck.with_suffix(".log.jsonl"))
    assert "random state restored" in json.loads(again3.with_suffix(".json").read_text())["training"]["resumed"]
    resumed = tmp_path / "model" / "resumed"
    train.main(small + ["--out", str(resumed), "--steps", "2", "--resume", str(ckpt)])
    assert steps(resumed.with_suffix(".log.jsonl")) == [1, 2, 3, 4]
    card = json.loads(resumed.with_suffix(".json").read_text())
    assert "Adam state restored" in card["training"]["resumed"] and card["depth_normalisation"] == "relative-40mm"

    # Graded targets and local features: a finished network resumed gains them, trains, says so in its card,
    # and tract runs the wider graph as PyTorch does.
    graded = tmp_path / "model" / "graded"
    train.main(small + ["--out", str(graded), "--steps", "1", "--graded-floor", "0.7", "--local",
                        "--resume", str(resumed.with_suffix(".pt"))])
    card = json.loads(graded.with_suffix(".json").read_text())
    assert "robustness" in card["training"]["loss"] and card["architecture"]["local_features"]
    assert load_checkpoint(graded.with_suffix(".pt")).local
    one = patches[:, 1:2].copy()
    np.save(tmp_path / "patches1.npy", one)
    run("score-npy", "--model", graded.with_suffix(".onnx"), "--patches", tmp_path / "patches1.npy",
        "--poses", tmp_path / "poses.npy", "--out", tmp_path / "scores1.npy")
    torch_scores = reference_scores(graded.with_suffix(".onnx"), one, poses)
    assert np.max(np.abs(torch_scores - np.load(tmp_path / "scores1.npy"))) < 1e-4

    # A served ONNX file alone becomes a checkpoint again: the same served function, batch-norm statistics that
    # make training mode agree with it on the batches they came from, and a resumed run that counts on.
    rebuilt = tmp_path / "model" / "rebuilt.pt"
    from_onnx.main(["--onnx", str(graded.with_suffix(".onnx")), "--data", str(ds), "--channels", "depth",
                    "--out", str(rebuilt), "--batches", "2", "--batch", "16"])
    net = load_checkpoint(rebuilt)
    assert net.local and net.channels == 1
    torch_scores = reference_scores(graded.with_suffix(".onnx"), one, poses)
    with torch.no_grad():
        again_scores = ServedModel(net)(torch.from_numpy(one), torch.from_numpy(poses)).numpy()
    assert np.max(np.abs(torch_scores - again_scores)) < 1e-5
    one_batch = list(training_batches(Split(ds, "train", "depth"), 1, 16, 15, 0.5, 3))
    fresh = from_onnx.calibrate(from_onnx.rebuild(from_onnx.served_weights(graded.with_suffix(".onnx"))), one_batch)
    with torch.no_grad():
        served = fresh.eval().forward_many(*one_batch[0])
        fresh.train()
        fresh.drop.p = 0.0
        trained = fresh.forward_many(*one_batch[0])
    assert torch.allclose(served, trained, atol=1e-3)
    assert not torch.allclose(fresh.trunk[0][1].running_var, torch.ones(1))
    onward = tmp_path / "model" / "onward"
    train.main(small + ["--out", str(onward), "--steps", "1", "--local", "--resume", str(rebuilt)])
    assert steps(onward.with_suffix(".log.jsonl")) == [1, 2, 3, 4, 5, 6]
    card = json.loads(onward.with_suffix(".json").read_text())
    assert [p["training"]["steps"] for p in card["earlier_phases"]][-1] == 5

    # A Depth model resumed as a Depth-IR run gains the IR channel, counts on, says so, and validates on the
    # exports it is told to; a Depth-IR checkpoint resumed as a Depth run is refused.
    with_ir = tmp_path / "model" / "with-ir"
    train.main(["--data", str(ds), "--val-data", str(ds), "--channels", "ir,depth",
                "--out", str(with_ir), "--steps", "1", "--batch", "16", "--val-every", "10", "--val-poses", "64",
                "--local", "--resume", str(onward.with_suffix(".pt"))])
    assert load_checkpoint(with_ir.with_suffix(".pt")).channels == 2
    assert steps(with_ir.with_suffix(".log.jsonl")) == [1, 2, 3, 4, 5, 6, 7]
    card = json.loads(with_ir.with_suffix(".json").read_text())
    assert "IR channel at zero weight" in card["training"]["resumed"] and card["channels"] == ["ir", "depth"]
    assert card["data"]["val_dataset"] == str(ds)
    with pytest.raises(SystemExit, match=r"2 input channel\(s\)"):
        train.main(small + ["--out", str(tmp_path / "model" / "refused"), "--steps", "1", "--local",
                            "--resume", str(with_ir.with_suffix(".pt"))])

    # A finished network resumed with more channels and units is widened, counts on, says so, and its ONNX
    # (every layer of another size) scores through tract as through PyTorch; a narrower one is refused.
    wider = tmp_path / "model" / "wider"
    train.main(small + ["--out", str(wider), "--steps", "1", "--local", "--resume", str(onward.with_suffix(".pt")),
                        "--widths", "8,16,24,24,24", "--hidden", "80"])
    net = load_checkpoint(wider.with_suffix(".pt"))
    assert (net.widths, net.hidden) == ([8, 16, 24, 24, 24], 80)
    assert steps(wider.with_suffix(".log.jsonl")) == [1, 2, 3, 4, 5, 6, 7]
    card = json.loads(wider.with_suffix(".json").read_text())
    assert "widened from widths [8, 16, 16, 16, 16], hidden 64" in card["training"]["resumed"]
    assert "Adam state restarted" in card["training"]["resumed"]
    assert card["architecture"]["trunk_widths"] == [8, 16, 24, 24, 24] and card["architecture"]["hidden"] == 80
    np.save(tmp_path / "patches1.npy", patches[:, 1:])
    run("score-npy", "--model", wider.with_suffix(".onnx"), "--patches", tmp_path / "patches1.npy",
        "--poses", tmp_path / "poses.npy", "--out", tmp_path / "scores-wider.npy")
    assert np.max(np.abs(reference_scores(wider.with_suffix(".onnx"), patches[:, 1:], poses)
                         - np.load(tmp_path / "scores-wider.npy"))) < 1e-4
    with pytest.raises(SystemExit, match="at least the network's"):
        train.main(small + ["--out", str(tmp_path / "model" / "refused"), "--steps", "1", "--local",
                            "--resume", str(wider.with_suffix(".pt")), "--hidden", "64"])

    # A Depth run with the dark dropout reads the IR to find what is dark and trains on the depth alone.
    dark = tmp_path / "model" / "dark"
    train.main(small + ["--out", str(dark), "--steps", "1", "--dark-dropout", "1.0"])
    assert load_checkpoint(dark.with_suffix(".pt")).channels == 1
    card = json.loads(dark.with_suffix(".json").read_text())
    assert card["channels"] == ["depth"] and "the IR read for it only" in card["training"]["sampler"]

    # Averaged checkpoints: the mean of each parameter, batch-norm statistics recomputed from training batches.
    a, b = load_checkpoint(graded.with_suffix(".pt")), load_checkpoint(onward.with_suffix(".pt"))
    mean = average.average([a, b])
    assert torch.allclose(mean.fc2.weight, (a.fc2.weight + b.fc2.weight) / 2)
    assert torch.all(mean.bn1.running_mean == 0)
    average.recompute_batch_norm(mean, Split(ds, "train", "depth"), 2, 16, 15, 0.5, 1)
    assert not torch.any(mean.bn1.running_mean == 0) and not mean.training


def test_graded_target_rises_with_robustness_from_the_floor():
    success = torch.tensor([0, 1, 1, 1, 1])
    robust = torch.tensor([0.0, 0.01, 0.3, 0.6, 0.9])
    t = train.graded_target(success, robust, 0.7)
    assert torch.allclose(t, torch.tensor([0.0, 0.7 + 0.3 * 0.01 / 0.6, 0.85, 1.0, 1.0]))
    assert torch.equal(train.graded_target(success, robust, 0.0), success.float())


def test_ir_augmentation_changes_only_the_ir_of_its_share_and_keeps_it_normalised():
    gen = torch.Generator().manual_seed(3)
    patches = torch.rand(400, 2, 224, 224) * 255
    ir = patches[:, 0]
    patches[:, 0] = (ir - ir.amin(dim=(1, 2), keepdim=True)) / (ir.amax(dim=(1, 2), keepdim=True)
                                                                  - ir.amin(dim=(1, 2), keepdim=True)) * 255
    before = patches.clone()
    after = train.augment_ir(patches.clone(), gen, 0.5)
    assert torch.equal(after[:, 1], before[:, 1]), "depth untouched"
    changed = (after[:, 0] != before[:, 0]).flatten(1).any(1)
    assert 150 < int(changed.sum()) < 250, "about half the IR changed"
    top = after[:, 0].flatten(1).amax(1)
    blank = top == 0
    assert 5 <= int(blank.sum()) <= 40, "about a tenth of those lose their IR, as a request without IR is served"
    assert torch.all(after[~blank, 0].flatten(1).amin(1) == 0) and torch.allclose(top[~blank], torch.tensor(255.0))
    assert torch.equal(train.augment_ir(before.clone(), gen, 0.0), before), "share 0 is no augmentation"


def test_dark_dropout_takes_the_depth_of_dark_surfaces_and_re_references_a_lost_centre():
    gen = torch.Generator().manual_seed(4)
    patches = torch.zeros(3, 2, 224, 224)
    patches[:, 0] = 200.0  # a bright floor
    patches[:, 1] = 100.0  # its depth, 28 units below the reference
    patches[:, 1, 80:144, 80:144] = 128.0  # a raised part at the centre, the reference
    patches[:, 0, 70:154, 70:154] = 5.0  # that part black in the IR, and a black ring of floor around it
    patches[2, 0] = 0.0  # a patch without IR
    eligible = torch.tensor([True, False, True])
    after = train.augment_dark_dropout(patches.clone(), gen, 1.0, eligible)
    # The black part lost its readings, and the black floor around it but a few pixels next to the bright floor,
    # where the bright floor lights the window.
    assert torch.all(after[0, 1, 78:146, 78:146] == 0) and torch.all(after[0, 1, 70, 70:154] > 0)
    # The centre lost, the depth is re-read against the nearest readings left: the floor is the reference now.
    assert torch.all(after[0, 1, :60] == 128.0) and torch.all(after[0, 1, 170:] == 128.0)
    assert torch.equal(after[0, 0], patches[0, 0]), "IR untouched"
    assert torch.equal(after[1], patches[1]), "not eligible: untouched"
    assert torch.equal(after[2], patches[2]), "no IR: nothing is known to be dark"
    bright = patches.clone()
    bright[:, 0] = 200.0
    assert torch.equal(train.augment_dark_dropout(bright.clone(), gen, 1.0), bright), "nothing dark, nothing lost"


def test_edge_spread_grows_or_shrinks_a_part_and_keeps_the_centre_the_reference():
    gen = torch.Generator().manual_seed(2)
    patches = torch.zeros(40, 2, 224, 224)
    patches[:, 0] = 77.0  # the IR, which the spread leaves alone
    patches[:, 1] = 100.0  # the floor, 28 units below the part
    patches[:, 1, 80:144, 80:144] = 128.0  # a raised part at the centre, the reference
    patches[:, 1, 0:4, 0:4] = 0.0  # a small hole in the corner
    after = train.augment_edge_spread(patches.clone(), gen, 0.5, 1)
    changed = [k for k in range(40) if not torch.equal(after[k], patches[k])]
    assert 10 <= len(changed) <= 30, "about half of the batch"
    grown = shrunk = 0
    for k in range(40):
        part = int((after[k, 1] == 128.0).sum())
        assert torch.equal(after[k, 0], patches[k, 0]), "IR untouched"
        assert after[k, 1, 112, 112] == 128.0, "the centre still reads the part, the reference"
        if k not in changed:
            continue
        if part > 64 * 64:
            grown += 1
            # Nearer surfaces spread over farther ones by the radius (4-16 px) and fill the small hole.
            assert (64 + 8) ** 2 <= part <= (64 + 32) ** 2 and int((after[k, 1] == 0).sum()) < 16
        else:
            shrunk += 1
            # Farther surfaces spread over the part, and the hole stays a hole.
            assert (64 - 32) ** 2 <= part <= (64 - 8) ** 2 and int((after[k, 1] == 0).sum()) == 16
        assert set(after[k, 1].unique().tolist()) <= {0.0, 100.0, 128.0}, "only the surfaces there"
    assert grown > 0 and shrunk > 0
    assert torch.equal(train.augment_edge_spread(patches.clone(), gen, 0.0, 1), patches), "share 0: untouched"
    # A ridge 6 px wide at the centre: an erosion takes it away, the centre reads the floor, and the floor is
    # the reference then (128), as the server references a patch; a dilation keeps the ridge there.
    ridge = torch.full((40, 1, 224, 224), 100.0)
    ridge[:, 0, :, 109:115] = 128.0
    spread = train.augment_edge_spread(ridge.clone(), gen, 1.0, 0)
    for k in range(40):
        d = spread[k, 0]
        if int((d == 128.0).sum()) == 224 * 224:
            continue  # the ridge lost: the floor re-read as 128
        assert int((d == 128.0).sum()) > 224 * 6 and bool((d == 100.0).any()), "the ridge grew over the floor"
    lost = sum(int((spread[k, 0] == 128.0).sum()) == 224 * 224 for k in range(40))
    assert 0 < lost < 40


def reference_scores(onnx_path, patches, poses):
    """PyTorch's scores for the exported model, from the weights saved beside the ONNX."""
    net = load_checkpoint(onnx_path.with_suffix(".pt"))
    with torch.no_grad():
        return ServedModel(net)(torch.from_numpy(patches), torch.from_numpy(poses)).numpy()


def test_rotation_moves_pixels_and_poses_together():
    img = torch.zeros(1, 1, 224, 224)
    img[0, 0, 30, 100] = 1.0  # pixel (x=100, y=30)
    pose = torch.tensor([[100.0, 30.0, 0.3]])
    for k in range(4):
        r, p = rotate(img, pose, k)
        y, x = divmod(int(torch.argmax(r)), 224)
        assert (x, y) == (int(p[0, 0]), int(p[0, 1]))
    # A direction along x becomes one along -y after one turn (rot90 is counter-clockwise on screen).
    _, p = rotate(img, torch.tensor([[0.0, 0.0, 0.0]]), 1)
    assert abs(float(p[0, 2]) - np.pi / 2) < 1e-6


def test_a_mirror_of_the_rows_moves_pixels_and_poses_together_and_keeps_left_and_right():
    img = torch.zeros(1, 1, 224, 224)
    img[0, 0, 30, 100] = 1.0  # pixel (x=100, y=30)
    img[0, 0, 30, 101] = 0.5  # its right-hand neighbour along the pose's axis (theta 0)
    pose = torch.tensor([[100.0, 30.0, 0.3]])
    r, p = flip_rows(img, pose)
    y, x = divmod(int(torch.argmax(r)), 224)
    assert (x, y) == (int(p[0, 0]), int(p[0, 1])) == (100, 193)
    assert float(r[0, 0, 193, 101]) == 0.5  # right stays right: the baseline's side is kept
    # The line of the closing axis is mirrored: theta to -theta (mod pi), and twice is the pose again.
    assert abs(float(p[0, 2]) - (np.pi - 0.3)) < 1e-6
    r2, p2 = flip_rows(r, p)
    assert torch.equal(r2, img) and torch.allclose(p2, pose, atol=1e-6)


def test_rows_views_draw_each_patch_as_it_is_or_mirrored_never_turned(tmp_path):
    split = Split(small_export(tmp_path), "train", "ir,depth")
    idx, patches, poses = train.draw_batch(split, 64, torch.Generator().manual_seed(3), 2, views="rows")
    seen = []
    for i, row in enumerate(split.pose_patch[idx[:, 0]]):
        patch, first = split.patches[row].float(), split.poses[idx[i]]
        if torch.equal(patch, patches[i]):
            assert torch.allclose(poses[i], first)
            seen.append("as is")
        else:
            mirrored, moved = flip_rows(patch.unsqueeze(0), first)
            assert torch.equal(mirrored[0], patches[i]) and torch.allclose(poses[i], moved, atol=1e-5)
            seen.append("mirrored")
    assert set(seen) == {"as is", "mirrored"}


def test_dihedral_views_draw_every_symmetry_of_the_square_with_its_poses_moved_alike(tmp_path):
    split = Split(small_export(tmp_path), "train", "ir,depth")
    idx, patches, poses = train.draw_batch(split, 96, torch.Generator().manual_seed(3), 2, views="dihedral")
    seen = set()
    for i, row in enumerate(split.pose_patch[idx[:, 0]]):
        patch, first = split.patches[row].float().unsqueeze(0), split.poses[idx[i]]
        views = []
        for mirrored in (False, True):
            for k in range(4):
                p, q = rotate(patch, first, k)
                if mirrored:
                    p, q = flip_rows(p, q)
                views.append(((k, mirrored), p[0], q))
        # A patch may look alike under two symmetries; its poses tell them apart.
        match = [v for v, p, q in views if torch.equal(p, patches[i]) and torch.allclose(q, poses[i], atol=1e-4)]
        assert match, f"sample {i} is none of its patch's eight views"
        seen.add(match[0])
    assert len(seen) == 8


def test_served_model_equals_one_pose_at_a_time():
    torch.manual_seed(0)
    patches = torch.rand(2, 1, 224, 224) * 255
    poses = torch.rand(2, 7, 3) * torch.tensor([223.0, 223.0, np.pi])
    for local in (False, True):
        net = GraspNet(1, local=local).eval()
        with torch.no_grad():
            if local:
                net.fc1.weight[:, -net.local_width:] = torch.randn(net.hidden, net.local_width)
            batched = ServedModel(net)(patches, poses)
            for i in range(2):
                for j in range(7):
                    logits = net(patches[i : i + 1], poses[i, j : j + 1])
                    assert abs(float(torch.softmax(logits, 1)[0, 1]) - float(batched[i, j])) < 1e-5


def test_local_features_start_as_the_same_function_and_read_along_the_axis():
    torch.manual_seed(1)
    net = GraspNet(1).eval()
    wide = net.with_local().eval()
    patches = torch.rand(2, 1, 224, 224) * 255
    poses = torch.rand(2, 5, 3) * torch.tensor([223.0, 223.0, np.pi])
    with torch.no_grad():
        assert torch.equal(ServedModel(net)(patches, poses), ServedModel(wide)(patches, poses))
    # A map that is 1 in one cell: the centre reads it at that cell, the jaws 56 px along the axis.
    fmap = torch.zeros(1, 1, 14, 14)
    fmap[0, 0, 7, 10] = 1.0  # cell centre (168, 120)
    at = local_features(fmap, torch.tensor([[[168.0, 120.0, 0.0]]]))[0, :, 0]
    beside = local_features(fmap, torch.tensor([[[112.0, 120.0, 0.0]]]))[0, :, 0]
    across = local_features(fmap, torch.tensor([[[112.0, 120.0, np.pi / 2]]]))[0, :, 0]
    assert at[0] > 0.1 and at[2] < 0.01  # one cell of a sigma-one-cell Gaussian: 1 / 2 pi
    assert beside[2] > 0.05 and beside[0] < 0.01  # one jaw of the two averaged
    assert across[2] < 0.01
    # theta and theta + pi read the same.
    flipped = local_features(fmap, torch.tensor([[[112.0, 120.0, np.pi]]]))[0, :, 0]
    assert torch.allclose(beside, flipped, atol=1e-6)


def net_with_statistics(channels: int, seed: int) -> GraspNet:
    """A network in eval mode whose batch-norm statistics are away from their defaults, so that a test of a
    function-preserving change sees them carried."""
    torch.manual_seed(seed)
    net = GraspNet(channels, local=True).eval()
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d | torch.nn.BatchNorm1d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
    return net


def test_a_depth_network_given_an_ir_channel_computes_the_same_function_until_trained():
    depth = net_with_statistics(1, 2)
    both = depth.with_ir().eval()
    assert both.channels == 2 and both.local
    patches = torch.rand(3, 2, 224, 224) * 255
    poses = torch.rand(3, 4, 3) * torch.tensor([223.0, 223.0, np.pi])
    with torch.no_grad():
        alone = ServedModel(depth)(patches[:, 1:], poses)
        assert torch.equal(ServedModel(both)(patches, poses), alone)
        # The IR does matter once its weights do.
        both.trunk[0][0].weight[:, 0] += 0.05
        assert not torch.allclose(ServedModel(both)(patches, poses), alone)
    with pytest.raises(ValueError, match="1 channel"):
        both.with_ir()


def test_a_widened_network_computes_the_same_function_until_trained():
    narrow = net_with_statistics(2, 3)
    wide = narrow.widened((12, 16, 24, 24, 32), 96).eval()
    assert (wide.widths, wide.hidden, wide.channels, wide.local) == ([12, 16, 24, 24, 32], 96, 2, True)
    patches = torch.rand(3, 2, 224, 224) * 255
    poses = torch.rand(3, 5, 3) * torch.tensor([223.0, 223.0, np.pi])
    with torch.no_grad():
        before = ServedModel(narrow)(patches, poses)
        assert torch.allclose(ServedModel(wide)(patches, poses), before, atol=1e-6)
        assert torch.allclose(wide(patches, poses[:, 0]), narrow(patches, poses[:, 0]), atol=1e-5)
        # Each added part does matter once the weights out of it into a unit that was there do: the last map's
        # channels into fc1's first unit, the hidden units into fc2's first and into fc3's success output.
        for weight, row, columns in ((wide.fc1.weight, 0, slice(16 * 14 * 14, 32 * 14 * 14)),
                                     (wide.fc2.weight, 0, slice(64, 96)), (wide.fc3.weight, 1, slice(64, 96))):
            saved = weight[row, columns].clone()
            weight[row, columns] += 1.0
            assert not torch.allclose(ServedModel(wide)(patches, poses), before, atol=1e-4)
            weight[row, columns] = saved
    with pytest.raises(ValueError, match="at least the network's"):
        wide.widened((8, 16, 16, 16, 16), 96)
    with pytest.raises(ValueError, match="at least the network's"):
        wide.widened((12, 16, 24, 24, 32), 64)


def test_proposed_patches_are_exported_and_drawn_at_their_share(tmp_path):
    run("synth", "--out", tmp_path / "scenes", "--scenes", "6", "--seed", "5", "--width", "320", "--height", "240")
    run("import", tmp_path / "scenes", "--data", tmp_path / "store")
    run("dataset", "--data", tmp_path / "store", "--out", tmp_path / "ds", "--val-fraction", "0.34",
        "--proposed", "20", "--centred", "0", "--background", "0")
    index = json.loads((tmp_path / "ds" / "index.json").read_text())
    assert index["proposed_per_scene"] == 20
    split = Split(tmp_path / "ds", "train", "depth")
    proposed = split.kind == PROPOSED
    # One proposed pose per proposed patch, its first, on a patch cut as /classify cuts it (class 3).
    first = torch.ones_like(split.pose_patch, dtype=torch.bool)
    first[1:] = split.pose_patch[1:] != split.pose_patch[:-1]
    assert int(proposed.sum()) == int(np.sum(split.patch_class == 3)) >= 20
    assert torch.all(first[proposed]) and np.all(split.patch_class[split.pose_patch[proposed].numpy()] == 3)
    # The sensor's errors make some of them false (all of them on one scene of the six), most of them right.
    assert 0 < len(split.proposed_negative) < len(split.proposed_positive)
    batch = balanced_batch(split, 40, torch.Generator().manual_seed(0), proposed_share=0.5)
    assert int(proposed[batch].sum()) == 20
    assert int(proposed[balanced_batch(split, 40, torch.Generator().manual_seed(0))].sum()) < 20
    # Cut as centred patches are, but drawn at their own share: with --centred 0 no pose is a centred one.
    assert len(split.centred_first) == len(split.centred_positive) == len(split.centred_negative) == 0
    assert int(proposed[balanced_batch(split, 40, torch.Generator().manual_seed(0), centred_share=0.5)].sum()) < 20


def test_noise_free_pairs_are_turned_with_their_patches_and_a_teacher_on_them_trains_the_network(tmp_path):
    run("synth", "--out", tmp_path / "scenes", "--scenes", "3", "--seed", "5", "--width", "320", "--height", "240")
    run("import", tmp_path / "scenes", "--data", tmp_path / "store")
    run("dataset", "--data", tmp_path / "store", "--out", tmp_path / "ds", "--val-fraction", "0.34",
        "--noise-free-pairs")
    split = Split(tmp_path / "ds", "train", "ir,depth", noise_free=True)
    every = torch.arange(len(split.patches))
    truth = split.noise_free_depth(every)
    assert truth.shape == (len(split.patches), 1, 224, 224) and truth.dtype == torch.uint8
    sensor = split.patches[:, 1:]
    # The true surface reads wherever the sensor does, and where it lost readings besides.
    assert not torch.any((sensor > 0) & (truth == 0)) and torch.any((sensor == 0) & (truth > 0))
    # The same draws with and without the pairs; each pair turned as its patch was.
    def drawn(paired):
        return train.draw_paired_batch(split, 24, torch.Generator().manual_seed(3), 4, None, 0.25, 0.0, paired)
    idx, patches, poses, noise_free = drawn(True)
    idx0, patches0, poses0, none = drawn(False)
    assert none is None and torch.equal(idx, idx0) and torch.equal(patches, patches0) and torch.equal(poses, poses0)
    for i, row in enumerate(split.pose_patch[idx[:, 0]]):
        turns = [k for k in range(4) if torch.equal(torch.rot90(split.patches[row].float(), k, dims=(1, 2)), patches[i])]
        assert turns and any(torch.equal(torch.rot90(truth[row].float(), k, dims=(1, 2)), noise_free[i]) for k in turns)
    # Two steps with a teacher: both consistency terms are logged, and the card says what was added.
    teacher = tmp_path / "teacher.pt"
    save_checkpoint(GraspNet(2, local=True), teacher)
    out = tmp_path / "model" / "paired"
    common = ["--data", str(tmp_path / "ds"), "--channels", "ir,depth", "--steps", "2", "--batch", "16",
              "--val-every", "1", "--val-poses", "64", "--local"]
    train.main(common + ["--out", str(out), "--teacher", str(teacher), "--noise-free-features", "1",
                         "--noise-free-distill", "0.5"])
    log = [json.loads(line) for line in out.with_suffix(".log.jsonl").read_text().splitlines()]
    assert all(r["noise_free_features"] > 0 and r["noise_free_distill"] > 0 for r in log)
    assert "teacher.pt" in json.loads(out.with_suffix(".json").read_text())["training"]["loss"]
    with pytest.raises(SystemExit, match="--teacher"):
        train.main(common + ["--out", str(out), "--noise-free-features", "1"])
    run("dataset", "--data", tmp_path / "store", "--out", tmp_path / "plain", "--val-fraction", "0.34")
    with pytest.raises(ValueError, match="--noise-free-pairs"):
        Split(tmp_path / "plain", "train", "depth", noise_free=True)
