"""Bin scenes from a renderer and objects that are not ours: Bullet's physics and TinyRenderer (pybullet).

`grasplab synth` and `foreign.py` were both written here, so the scenes they make share our idea of what a bin
and a part look like. This module takes both from elsewhere: the objects are pybullet_data's (its 1000
procedurally generated `random_urdfs` meshes, used in published grasping work, and its jenga block, lego brick,
domino and duck), dropped into pybullet_data's `traybox` (or onto its plane) and left to settle by Bullet's
physics; the depth is pybullet's own z-buffer (ER_TINY_RENDERER, CPU, no display) read back as metric z. The
sensor is a stereo pair again, but found another way than in `foreign.py`: the scene is rendered a second time
from the second imager, and a pixel the second imager's z-buffer does not see is a shadow (no reading). On top:
disparity noise and quantisation, dark objects dropping out, steep faces, speckle holes. The IR image is
TinyRenderer's shaded grey image, with and without projector dots. It writes the layout `grasplab import`
reads, without labels (SPEC §9's measures need only the noise-free depth):

    python -m grasplab_train.bullet --out DIR --scenes 8 --seed 9700 [--family NAME] [--sensor matched]

`--sensor matched` keeps the scenes (objects, tray, camera) and finds the depth another way: by block matching
the two IR images an active stereo camera would see (`matching.py`), with no rule for where readings go.

Families: `b-random` (the random meshes), `b-blocks` (jenga, lego, domino), `b-heap` (both, and the duck).
Deterministic per seed (Bullet in DIRECT mode with deterministic pair ordering).
"""

import numpy as np
import pybullet as pb
import pybullet_data
from PIL import Image

from . import matching
from .foreign import scene_arguments, write_scenes

FAMILIES = ("b-random", "b-blocks", "b-heap")
BASELINE = 0.05  # metres between the two imagers
DEPTH_UNITS = (0.001, 0.0001)
NEAR, FAR = 0.1, 3.0  # the z-buffer's clipping planes (metres)
# pybullet_data's other small objects: (path, scale range). Jenga's block is 1.5 × 2.5 × 7.5 cm at scale 1.
BLOCKS = (("jenga/jenga.urdf", (0.7, 1.1)), ("lego/lego.urdf", (1.0, 2.0)), ("domino/domino.urdf", (0.8, 1.4)))
DUCK = ("duck_vhacd.urdf", (0.4, 0.7))
GENERATOR = "pybullet TinyRenderer, pybullet_data objects (training/grasplab_train/bullet.py)"


def _object(rng, family):
    """One object to drop: its URDF path and scale."""
    choice = family if family != "b-heap" else str(rng.choice(["b-random", "b-blocks", "duck"], p=[0.55, 0.4, 0.05]))
    if choice == "b-random":
        i = int(rng.integers(1000))
        return f"random_urdfs/{i:03d}/{i:03d}.urdf", rng.uniform(0.6, 1.2)
    path, (lo, hi) = DUCK if choice == "duck" else BLOCKS[rng.integers(len(BLOCKS))]
    return path, rng.uniform(lo, hi)


def _render(client, eye, forward, up, width, height, fx, light):
    """Depth (camera z, metres; 0 where nothing within FAR), grey image and object ids from one camera."""
    fovy = 2 * np.degrees(np.arctan(height / 2 / fx))
    view = pb.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist(), physicsClientId=client)
    proj = pb.computeProjectionMatrixFOV(fovy, width / height, NEAR, FAR, physicsClientId=client)
    _, _, rgba, zbuf, seg = pb.getCameraImage(width, height, view, proj, renderer=pb.ER_TINY_RENDERER,
                                              lightDirection=light.tolist(), shadow=0, physicsClientId=client)
    zbuf = np.asarray(zbuf, dtype=np.float64).reshape(height, width)
    z = FAR * NEAR / (FAR - (FAR - NEAR) * zbuf)
    z[zbuf >= 1.0 - 1e-7] = 0.0
    rgb = np.asarray(rgba, dtype=np.float64).reshape(height, width, 4)[..., :3]
    return z, rgb @ np.array([0.299, 0.587, 0.114]), np.asarray(seg).reshape(height, width)


def second_imager_sees(clean, second, fx):
    """Which pixels of the first imager's z-buffer `clean` the second imager, BASELINE to its right (image +x)
    with the same orientation, sees too: the point reprojected into its z-buffer `second` is the nearest thing
    there. Elsewhere a stereo sensor matches nothing (its shadow), and the left band it never sees."""
    height, width = clean.shape
    v, u = np.mgrid[0:height, 0:width]
    z = np.where(clean > 0, clean, np.inf)
    u2 = np.round(u - fx * BASELINE / z).astype(np.int64)
    inside = (u2 >= 0) & (u2 < width) & (clean > 0)
    seen = np.zeros_like(inside)
    seen[inside] = np.abs(second[v[inside], u2[inside]] - clean[inside]) < 0.003 + 0.01 * clean[inside]
    return seen


def scene(seed, family=None, width=None, height=None, sensor="rules"):
    """Drop, settle and render one scene: the dict `foreign.write` takes (sensor and noise-free depth in metres,
    IR, fx, depth unit, family, seed), which pixels show a dark object, and why readings were lost. `sensor`:
    `rules` (the losses written down, below) or `matched` (depth found by matching an IR pair, `matching.py`)."""
    rng = np.random.default_rng(seed)
    family = family or FAMILIES[rng.integers(len(FAMILIES))]
    width, height = width or int(rng.choice([640, 848])), height or 480
    fx = rng.uniform(400, 650)
    unit = float(rng.choice(DEPTH_UNITS))
    client = pb.connect(pb.DIRECT)
    try:
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=client)
        pb.setGravity(0, 0, -9.81, physicsClientId=client)
        pb.loadURDF("plane.urdf", physicsClientId=client)
        in_tray = rng.random() < 0.75
        tray_scale = rng.uniform(0.45, 0.8)
        if in_tray:  # pybullet's tray: 0.6 m square at scale 1, walls sloped outwards
            tray = pb.loadURDF("tray/traybox.urdf", [0, 0, 0], pb.getQuaternionFromEuler([0, 0, rng.uniform(-0.3, 0.3)]),
                               globalScaling=tray_scale, useFixedBase=True, physicsClientId=client)
            pb.changeVisualShape(tray, -1, rgbaColor=[*([rng.uniform(0.2, 0.9)] * 3), 1], physicsClientId=client)
        spread = 0.17 * tray_scale / 0.6 if in_tray else 0.12
        bodies = []
        for _ in range(int(rng.integers(8, 26))):
            path, scale = _object(rng, family)
            pos = [rng.uniform(-spread, spread), rng.uniform(-spread, spread), rng.uniform(0.12, 0.25)]
            orn = pb.getQuaternionFromEuler(rng.uniform(0, 2 * np.pi, 3).tolist())
            body = pb.loadURDF(path, pos, orn, globalScaling=scale, physicsClientId=client)
            grey = rng.uniform(0.03, 0.15) if rng.random() < 0.3 else rng.uniform(0.35, 0.95)
            tint = np.clip(grey * rng.uniform(0.85, 1.15, 3), 0, 1)
            pb.changeVisualShape(body, -1, rgbaColor=[*tint, 1], physicsClientId=client)
            bodies.append((body, grey))
            for _ in range(60):
                pb.stepSimulation(physicsClientId=client)
        for _ in range(480):
            pb.stepSimulation(physicsClientId=client)

        # A camera above the bin looking down, a little tilted and off centre.
        cam_h = rng.uniform(0.45, 0.9)
        eye = np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), cam_h])
        target = np.array([rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), 0.0])
        forward = (target - eye) / np.linalg.norm(target - eye)
        yaw = rng.uniform(0, 2 * np.pi)
        up = np.cross(forward, np.cross(np.array([np.cos(yaw), np.sin(yaw), 0.0]), forward))
        up /= np.linalg.norm(up)
        right = np.cross(forward, up)  # image +x
        light = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(1.5, 3)])
        clean, grey_img, seg = _render(client, eye, forward, up, width, height, fx, light)
        second, grey_second, _ = _render(client, eye + BASELINE * right, forward, up, width, height, fx, light)
        dark_ids = [b for b, g in bodies if g < 0.2]
    finally:
        pb.disconnect(client)

    dark = np.isin(seg & ((1 << 24) - 1), dark_ids)
    if sensor == "matched":
        depth, ir, lost = matching.sensor_depth(rng, clean, second, grey_img, grey_second, fx, BASELINE)
        return {"depth": depth, "clean": clean, "ir": ir, "fx": fx, "unit": unit, "family": family,
                "seed": int(seed), "dark": dark, "lost": lost}
    seen = second_imager_sees(clean, second, fx)

    # Disparity noise and sub-pixel quantisation (so depth noise grows with z²), then the depth unit.
    disp = fx * BASELINE / np.maximum(clean, 1e-6)
    disp = np.round((disp + rng.normal(0, rng.uniform(0.05, 0.1), disp.shape)) * 16) / 16
    depth = np.where(seen, fx * BASELINE / np.maximum(disp, 1e-6), 0.0)
    # Steep faces (from the clean depth's slope) and dark objects (in blobs) return nothing.
    gy, gx = np.gradient(clean)
    slope = np.hypot(gx, gy) * fx / np.maximum(clean, 1e-6)
    steep = slope > np.tan(np.radians(75))
    depth[steep] = 0.0
    coarse = Image.fromarray((rng.random((height // 12 + 2, width // 12 + 2)) * 255).astype(np.uint8))
    blob = np.asarray(coarse.resize((width, height), Image.BILINEAR), dtype=np.float64) / 255
    dropout = dark & (blob < 0.6)
    depth[dropout] = 0.0
    speckle = rng.random((height, width)) < 0.002
    depth[speckle] = 0.0

    ir = grey_img * rng.uniform(0.7, 1.0)
    if rng.random() < 0.5:  # projector dots
        ir = ir * (0.8 + 0.6 * (rng.random((height, width)) < 0.05))
    ir = np.clip(ir + rng.normal(0, 2.0, ir.shape), 0, 255).astype(np.uint8)
    return {"depth": depth, "clean": clean, "ir": ir, "fx": fx, "unit": unit, "family": family,
            "seed": int(seed), "dark": dark,
            # Why a pixel has no reading (a pixel may have several reasons).
            "lost": {"shadow": ~seen, "steep": steep, "dark": dropout, "speckle": speckle}}


def main():
    """The command line (module docs)."""
    ap = scene_arguments(__doc__.split("\n")[0], FAMILIES, 9700)
    ap.add_argument("--sensor", choices=("rules", "matched"), default="rules",
                    help="rules: readings lost where written down; matched: depth found by block matching")
    args = ap.parse_args()
    generator = GENERATOR + (", depth by block matching (matching.py)" if args.sensor == "matched" else "")
    write_scenes(args, FAMILIES, "bullet", generator, lambda seed, family: scene(seed, family, sensor=args.sensor))


if __name__ == "__main__":
    main()
