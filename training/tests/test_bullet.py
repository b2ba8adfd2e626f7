"""Scenes from pybullet (grasplab_train.bullet): its z-buffer read as metric depth, the stereo shadow found by
rendering from the second imager, determinism, and dark objects dropping out."""

import numpy as np
import pybullet as pb
import pybullet_data

from grasplab_train import bullet, matching


def render_box(height=0.5, size=161, fx=300.0, half=0.02, top=0.03, greys=False):
    """A box on pybullet's plane under a camera `height` above, looking straight down (image +x = world +x):
    the first imager's depth and the second imager's, from BASELINE to its right (and their grey images)."""
    client = pb.connect(pb.DIRECT)
    try:
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        pb.loadURDF("plane.urdf", physicsClientId=client)
        shape = [half, half, top / 2]
        pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=shape, physicsClientId=client),
                           pb.createVisualShape(pb.GEOM_BOX, halfExtents=shape, physicsClientId=client),
                           [0, 0, top / 2], physicsClientId=client)
        eye, forward, up = np.array([0, 0, height]), np.array([0.0, 0, -1]), np.array([0.0, 1, 0])
        light = np.array([0.0, 0, 1])
        first, grey_first, _ = bullet._render(client, eye, forward, up, size, size, fx, light)
        second, grey_second, _ = bullet._render(client, eye + np.array([bullet.BASELINE, 0, 0]), forward, up, size,
                                                size, fx, light)
    finally:
        pb.disconnect(client)
    return (first, second, grey_first, grey_second) if greys else (first, second)


def test_the_z_buffer_reads_as_metric_depth():
    depth, _ = render_box()
    c = len(depth) // 2
    assert abs(depth[c, c] - (0.5 - 0.03)) < 1e-3  # the box's top
    assert abs(depth[0, 0] - 0.5) < 1e-3 and abs(depth[-1, -1] - 0.5) < 1e-3  # the plane
    # The box's top is 2 · 0.02 m wide: fx · 0.04 / 0.47 pixels.
    row = depth[c] < 0.49
    assert abs(row.sum() - 300.0 * 0.04 / 0.47) <= 2


def test_the_shadow_lies_beside_raised_edges_away_from_the_second_imager():
    first, second = render_box()
    unseen = ~bullet.second_imager_sees(first, second, 300.0)
    band = 300.0 * bullet.BASELINE / 0.5  # the left band the second imager never sees
    assert unseen[:, : int(band) - 1].all()
    rest = unseen[:, int(band) + 2 :]
    ys, xs = np.nonzero(rest)
    xs = xs + int(band) + 2
    assert len(xs) > 0
    # Only on the floor, left of the box (the side away from the imager at +x), no wider than the box's
    # top edge hides: from the top's left edge to where the second imager's line over it meets the floor.
    c = (len(first) - 1) / 2
    near = c - 300.0 * 0.02 / 0.47
    hidden = (0.02 + bullet.BASELINE) * 0.5 / 0.47 - bullet.BASELINE
    far = c - 300.0 * hidden / 0.5
    assert xs.min() >= far - 2 and xs.max() <= near + 2 and len(set(xs)) >= 2
    assert np.all(first[:, int(band) + 2 :][rest] > 0.49)
    # The box's right side, towards the second imager, is seen.
    assert not unseen[int(c), int(c + 300.0 * 0.02 / 0.47) + 3 :].any()


def test_scenes_are_deterministic_and_dark_objects_drop_out_more():
    a, b = bullet.scene(5, "b-heap", 320, 240), bullet.scene(5, "b-heap", 320, 240)
    for k in ("depth", "clean", "ir"):
        assert np.array_equal(a[k], b[k])
    c = bullet.scene(6, "b-heap", 320, 240)
    assert not np.array_equal(a["clean"], c["clean"])
    assert a["unit"] in bullet.DEPTH_UNITS and 400 <= a["fx"] <= 650
    # The noise-free depth sees everything in view; the sensor loses some of it.
    assert (a["clean"] > 0).all() and 0.01 < (a["depth"] == 0).mean() < 0.5
    lost_dark, lost_bright = [], []
    for seed in range(7, 11):
        s = bullet.scene(seed, "b-random", 320, 240)
        gone = s["depth"] == 0
        if s["dark"].any():
            lost_dark.append(gone[s["dark"]].mean())
        lost_bright.append(gone[~s["dark"]].mean())
    assert lost_dark and np.mean(lost_dark) > 2 * np.mean(lost_bright)


def test_matching_finds_a_known_shift_and_nothing_where_the_second_image_has_no_window():
    rng = np.random.default_rng(1)
    left = rng.uniform(0, 255, (60, 120))
    right = np.zeros_like(left)
    right[:, :-12] = left[:, 12:]  # the first image's pixel u is the second's u − 12
    right += rng.normal(0, 1.0, right.shape)
    disp, lost = matching.match(left, right, 4, 20, radius=3)
    assert np.all(disp[:, :12] == 0)  # no window in the second image to match them with
    inner = disp[3:-3, 18:-3]
    assert (inner > 0).mean() > 0.98
    assert np.all(np.abs(inner[inner > 0] - 12.0) <= 2 / matching.SUBPIXEL) and np.median(inner) == 12.0
    assert lost["lr"][3:-3, 18:-3].mean() < 0.02


def test_the_matched_sensor_reads_the_box_loses_its_shadow_and_dark_surfaces():
    first, second, grey_first, grey_second = render_box(size=241, fx=450.0, greys=True)
    depth, ir, _ = matching.sensor_depth(np.random.default_rng(3), first, second, grey_first, grey_second, 450.0,
                                         bullet.BASELINE)
    assert ir.dtype == np.uint8 and ir.shape == first.shape
    read = depth > 0
    # Where it reads, it reads the surface: the box's top and the plane, within a percent.
    assert np.median(np.abs(depth[read] - first[read]) / first[read]) < 0.01
    shadow = ~bullet.second_imager_sees(first, second, 450.0)
    band = int(450.0 * bullet.BASELINE / 0.5) + 8
    shadow[:, :band] = False
    # (a window's worth of the narrow shadow beside the seen floor still matches, fattening the floor)
    assert shadow.sum() > 50 and read[shadow].mean() < 0.4
    seen = bullet.second_imager_sees(first, second, 450.0)
    seen[:, :band] = False
    assert read[seen].mean() > 0.85
    # The same scene at about 1 % reflectance: the dots drown in the imagers' noise and far fewer pixels match.
    dark, _, _ = matching.sensor_depth(np.random.default_rng(3), first, second, grey_first * 0.01,
                                       grey_second * 0.01, 450.0, bullet.BASELINE)
    assert (dark[seen] > 0).mean() < 0.5 * read[seen].mean()
