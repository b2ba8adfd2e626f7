"""The independent renderer (grasplab_train.foreign): exact solids, the stereo shadow, determinism, and
its scenes measured by `grasplab eval` without labels."""

import json

import numpy as np

from grasplab_bin import ROOT, run
from grasplab_train import foreign
from grasplab_train.foreign import Camera, Prim, cast, second_imager_sees

FLOOR = Prim("box", (1.0, 1.0, 0.5), np.eye(3), (0, 0, -0.5), 0.5)


def overhead(height=0.5, size=201, fx=400.0):
    """A camera `height` above the floor looking straight down, x to the world's +x."""
    c = (size - 1) / 2
    return Camera(np.diag([1.0, -1.0, -1.0]), (0, 0, height), fx, c, c, size, size)


def test_solids_are_hit_exactly():
    cam = overhead()
    r, h, wall = 0.02, 0.03, 0.003
    cup = [Prim("cyl", (r, h / 2, r - wall), np.eye(3), (0, 0, h / 2), 0.8),
           Prim("cyl", (r, 0.001, 0.0), np.eye(3), (0, 0, 0.001), 0.8)]
    ball = Prim("sphere", (0.01,), np.eye(3), (0.1, 0, 0.01), 0.8)
    t, normal, _ = cast([FLOOR, ball, *cup], cam.pos, cam.rays(), cam.window(cam.pos))
    depth = t.reshape(cam.height, cam.width)
    centre = cam.width // 2
    assert abs(depth[centre, centre] - (0.5 - 0.002)) < 1e-9  # through the cup's opening onto its bottom
    rim = centre + round(cam.fx * (r - wall / 2) / (0.5 - h))
    assert abs(depth[centre, rim] - (0.5 - h)) < 1e-9  # the rim's top
    assert abs(depth[centre, centre + round(cam.fx * 0.1 / 0.48)] - 0.48) < 2e-5  # the ball's top
    assert abs(depth[0, 0] - 0.5) < 1e-9  # the floor
    up = normal.reshape(cam.height, cam.width, 3)[centre, rim]
    assert np.allclose(up, [0, 0, 1])


def test_the_shadow_lies_beside_raised_edges_away_from_the_second_imager():
    cam = overhead()
    block = Prim("box", (0.02, 0.02, 0.025), np.eye(3), (0, 0, 0.025), 0.8)
    t, _, _ = cast([FLOOR, block], cam.pos, cam.rays(), cam.window(cam.pos))
    unseen = ~second_imager_sees([FLOOR, block], cam, t).reshape(cam.height, cam.width)
    assert unseen.any()
    # The left band the second imager does not see at all (as on a D400: fx·baseline/z pixels wide)...
    band = cam.fx * foreign.BASELINE / 0.5
    assert unseen[:, : int(band) - 1].all() and not unseen[:, int(band) + 2:].all()
    ys, xs = np.nonzero(unseen[:, int(band) + 2:])
    xs = xs + int(band) + 2
    # ...and besides it only on the floor to the block's left (the side away from the imager at +x):
    # from where the camera sees past the block's top edge to where that edge hides the floor from the
    # second imager (its line of sight over the edge meets the floor at |x| = hidden).
    near = cam.cx - cam.fx * 0.02 / 0.45
    hidden = (0.02 + foreign.BASELINE) * 0.5 / 0.45 - foreign.BASELINE
    far = cam.cx - cam.fx * hidden / 0.5
    assert far < near - 3
    assert xs.min() >= far - 1 and xs.max() <= near + 1 and len(set(xs)) >= 3
    assert np.all(t.reshape(cam.height, cam.width)[unseen] > 0.499)
    # A flat floor casts no shadow at all.
    t, _, _ = cast([FLOOR], cam.pos, cam.rays(), cam.window(cam.pos))
    assert second_imager_sees([FLOOR], cam, t).reshape(cam.height, cam.width)[:, int(band) + 2:].all()


def test_scenes_are_deterministic_and_dark_parts_drop_out_more():
    a, b = foreign.scene(77, "f-heap", 320, 240), foreign.scene(77, "f-heap", 320, 240)
    for k in ("depth", "clean", "ir"):
        assert np.array_equal(a[k], b[k])
    # --scale: the same scene at twice the resolution and fx (so the same metric sizes).
    twice = foreign.scene(77, "f-heap", 320, 240, scale=2)
    assert twice["clean"].shape == (480, 640) and twice["fx"] == 2 * a["fx"]
    assert abs(np.median(twice["clean"]) - np.median(a["clean"])) < 0.002
    c = foreign.scene(78, "f-heap", 320, 240)
    assert not np.array_equal(a["clean"], c["clean"])
    assert a["unit"] in foreign.DEPTH_UNITS and 420 <= a["fx"] <= 680
    # Dark surfaces (albedo below 0.2) lose more readings than bright ones, over a few scenes.
    dark = bright = np.zeros(2)
    for seed in range(5):
        s = foreign.scene(seed, "f-heap", 320, 240)
        lost = (s["depth"] == 0) & (s["clean"] > 0)
        dark = dark + [lost[s["albedo"] < 0.2].sum(), (s["albedo"] < 0.2).sum()]
        bright = bright + [lost[s["albedo"] >= 0.3].sum(), (s["albedo"] >= 0.3).sum()]
    assert dark[1] > 0 and dark[0] / dark[1] > 2 * bright[0] / bright[1]


def test_eval_measures_foreign_scenes_without_labels(tmp_path):
    out = tmp_path / "scenes"
    out.mkdir()
    for i, family in enumerate(("f-cups", "f-pegs")):
        foreign.write(foreign.scene(100 + i, family, 320, 240), out, f"f{i}")
    meta = json.loads((out / "f0.json").read_text())
    assert meta["family"] == "f-cups" and meta["depth_scale"] in foreign.DEPTH_UNITS
    store = tmp_path / "store"
    run("import", out, "--data", store, "--folder", "foreign")
    report = tmp_path / "eval.json"
    run("eval", "--data", store, "--models", ROOT / "models", "--model", "grasp-depth", "--all", "--no-tables",
        "--balanced-poses", "20", "--json", report)
    rows = {r["folder"]: r for r in json.loads(report.read_text())["balanced"]}
    assert {"foreign/f-cups", "foreign/f-pegs", "all"} <= set(rows)
