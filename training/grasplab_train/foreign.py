"""A second, independent renderer of bin scenes, for measuring the models on a renderer they never saw.

`grasplab synth` made every scene the models were trained on, so its families only test other parts
and bins seen *through the same renderer*. This module shares no code, no parameters and no shapes
with it: parts are analytic solids (pegs, bars, balls, cups with bottoms, lying tubes, angle sections,
U channels, plates, big blocks) ray-cast from a pinhole camera; the bin has vertical walls; the depth
sensor is modelled in disparity, with shadows found by ray-casting from the second imager, foreground
fattening at edges, and a choice of three depth units (1 mm, 0.1 mm, 0.125 mm). It writes the layout
`grasplab import` reads (no labels: the measures of SPEC §9 need only the noise-free depth):

    python -m grasplab_train.foreign --out DIR --scenes 8 --seed 9000 [--family NAME]

then `grasplab import DIR --data STORE --folder foreign` and `grasplab eval --data STORE --model M --all
--multigrasp`. Every scene's `NAME.json` names its family (`f-pegs`, `f-cups`, `f-angles`, `f-balls`,
`f-heap`), so eval reports each one. Deterministic per seed.
"""

import argparse
import json
from pathlib import Path

import numpy as np
from PIL import Image

FAMILIES = ("f-pegs", "f-cups", "f-angles", "f-balls", "f-heap")
# The parts each family draws from (a name of `_part`).
FAMILY_PARTS = {
    "f-pegs": ("peg", "bar", "peg", "plate"),
    "f-cups": ("cup", "tube", "cup", "block"),
    "f-angles": ("angle", "channel", "angle", "plate"),
    "f-balls": ("ball", "ball", "plate", "peg"),
    "f-heap": ("peg", "bar", "ball", "cup", "tube", "angle", "channel", "plate", "block"),
}
BASELINE = 0.05  # metres between the two imagers of the stereo sensor
DEPTH_UNITS = (0.001, 0.0001, 0.000125)


# ---------------------------------------------------------------------------------------------- geometry
def rot_x(a):
    """Rotation by `a` radians about the x axis."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    """Rotation by `a` radians about the y axis."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    """Rotation by `a` radians about the z axis."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


class Prim:
    """One analytic solid placed in the world: `kind` box (half extents), cyl (radius, half height, inner
    radius; axis local z) or sphere (radius); `rot`/`pos` map local to world."""

    def __init__(self, kind, params, rot, pos, albedo):
        self.kind, self.params, self.rot, self.pos, self.albedo = kind, params, np.asarray(rot), np.asarray(pos), albedo

    def radius(self):
        """Radius of a sphere about `pos` that holds the solid."""
        if self.kind == "box":
            return float(np.linalg.norm(self.params))
        if self.kind == "cyl":
            return float(np.hypot(self.params[0], self.params[1]))
        return float(self.params[0])

    def placed(self, rot, pos):
        """This solid moved by a rigid motion applied after its own."""
        return Prim(self.kind, self.params, rot @ self.rot, rot @ self.pos + pos, self.albedo)

    def hit(self, origin, dirs):
        """Ray parameter of the first entry (inf on a miss) and the world normal there, for rays
        `origin + t·dirs` (`origin` [3] or [N, 3], `dirs` [N, 3])."""
        o = (np.broadcast_to(origin, dirs.shape) - self.pos) @ self.rot
        d = dirs @ self.rot
        if self.kind == "box":
            t, n = _hit_box(o, d, np.asarray(self.params))
        elif self.kind == "cyl":
            t, n = _hit_cyl(o, d, *self.params)
        else:
            t, n = _hit_sphere(o, d, self.params[0])
        return t, n @ self.rot.T


def _hit_box(o, d, half):
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
        t1, t2 = (-half - o) * inv, (half - o) * inv
    tmin, tmax = np.minimum(t1, t2), np.maximum(t1, t2)
    axis = np.argmax(tmin, axis=1)
    enter, leave = tmin.max(axis=1), tmax.min(axis=1)
    ok = (enter <= leave) & (enter > 1e-6)
    n = np.zeros_like(o)
    rows = np.arange(len(o))
    n[rows, axis] = -np.sign(d[rows, axis])
    return np.where(ok, enter, np.inf), n


def _hit_cyl(o, d, r, h, ri):
    best = np.full(len(o), np.inf)
    n = np.zeros_like(o)

    def keep(t, normal, ok):
        nonlocal best
        ok = ok & (t > 1e-6) & (t < best)
        best = np.where(ok, t, best)
        n[ok] = normal[ok]

    with np.errstate(divide="ignore", invalid="ignore"):
        for cap in (h, -h):
            t = (cap - o[:, 2]) / np.where(np.abs(d[:, 2]) < 1e-12, 1e-12, d[:, 2])
            p = o + t[:, None] * d
            rr = p[:, 0] ** 2 + p[:, 1] ** 2
            normal = np.zeros_like(o)
            normal[:, 2] = np.sign(cap)
            keep(t, normal, (rr <= r * r) & (rr >= ri * ri))
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = 2 * (o[:, 0] * d[:, 0] + o[:, 1] * d[:, 1])
        for radius, sign in ((r, -1.0), (ri, 1.0)):
            if radius <= 0:
                continue
            c = o[:, 0] ** 2 + o[:, 1] ** 2 - radius * radius
            disc = b * b - 4 * a * c
            # Outer wall: the entering root; inner wall: the root where the ray leaves the hole.
            t = (-b + sign * np.sqrt(np.maximum(disc, 0))) / (2 * np.maximum(a, 1e-18))
            p = o + t[:, None] * d
            normal = np.stack([p[:, 0], p[:, 1], np.zeros(len(o))], axis=1) / radius * (-sign)
            keep(t, normal, (disc >= 0) & (a > 1e-18) & (np.abs(p[:, 2]) <= h))
    return best, n


def _hit_sphere(o, d, r):
    b = np.einsum("ij,ij->i", o, d)
    a = np.einsum("ij,ij->i", d, d)
    c = np.einsum("ij,ij->i", o, o) - r * r
    disc = b * b - a * c
    t = (-b - np.sqrt(np.maximum(disc, 0))) / a
    ok = (disc >= 0) & (t > 1e-6)
    p = o + t[:, None] * d
    return np.where(ok, t, np.inf), p / r


def cast(prims, origin, dirs, window=None):
    """Nearest hit over `prims`: ray parameter (inf where nothing), normal, albedo. `window(prim)`, if
    given, names the only rays that can reach a solid (indices), which keeps scenes quick."""
    best = np.full(len(dirs), np.inf)
    normal = np.zeros_like(dirs)
    albedo = np.zeros(len(dirs))
    for p in prims:
        idx = window(p) if window else slice(None)
        o = origin if np.ndim(origin) == 1 else origin[idx]
        t, n = p.hit(o, dirs[idx])
        sub = best[idx]
        closer = t < sub
        sub[closer] = t[closer]
        best[idx] = sub
        nn, aa = normal[idx], albedo[idx]
        nn[closer], aa[closer] = n[closer], p.albedo
        normal[idx], albedo[idx] = nn, aa
    return best, normal, albedo


def pinhole_window(origin, cam_rot, fx, cx, cy, width, height):
    """The rays of a pinhole image grid (row-major) that can reach a solid: its bounding sphere's box."""

    def window(p):
        centre = (p.pos - origin) @ cam_rot
        r = p.radius()
        if centre[2] - r <= 0.01:
            return slice(None)
        half = fx * r / (centre[2] - r) + 2
        u, v = centre[0] / centre[2] * fx + cx, centre[1] / centre[2] * fx + cy
        u0, u1 = int(max(0, u - half)), int(min(width, u + half + 1))
        v0, v1 = int(max(0, v - half)), int(min(height, v + half + 1))
        if u0 >= u1 or v0 >= v1:
            return np.zeros(0, int)
        return (np.arange(v0, v1)[:, None] * width + np.arange(u0, u1)[None, :]).ravel()

    return window


class Camera:
    """A pinhole camera: `rot` maps its frame (x right, y down, z forward) to the world, `pos` is its centre."""

    def __init__(self, rot, pos, fx, cx, cy, width, height):
        self.rot, self.pos = np.asarray(rot, float), np.asarray(pos, float)
        self.fx, self.cx, self.cy, self.width, self.height = fx, cx, cy, width, height
        self._rays = None

    def rays(self):
        """World directions of every pixel's ray (row-major), scaled so the camera-frame z is 1: a ray's
        parameter at a hit is the depth there. Worked out once per camera (the scene and its second
        imager both cast them)."""
        if self._rays is None:
            us, vs = np.meshgrid(np.arange(self.width), np.arange(self.height))
            rays = np.stack([(us - self.cx) / self.fx, (vs - self.cy) / self.fx, np.ones(us.shape)], axis=-1)
            self._rays = rays.reshape(-1, 3) @ self.rot.T
        return self._rays

    def window(self, origin):
        """`cast`'s window for this image grid seen from `origin` (the camera or its second imager)."""
        return pinhole_window(origin, self.rot, self.fx, self.cx, self.cy, self.width, self.height)


def second_imager_sees(prims, cam, t):
    """Whether the stereo sensor's second imager, BASELINE to the camera's right, sees each pixel's
    surface point (`t` from the camera's own cast): a point it cannot see has no reading, the shadow."""
    rays = cam.rays()
    cam2 = cam.pos + cam.rot @ np.array([BASELINE, 0, 0])
    t2, _, _ = cast(prims, cam2, rays, cam.window(cam2))
    z2 = np.where(np.isfinite(t2), t2, np.inf).reshape(cam.height, cam.width)
    pc = (cam.pos + np.where(np.isfinite(t), t, 0)[:, None] * rays - cam2) @ cam.rot  # the second imager's frame
    with np.errstate(divide="ignore", invalid="ignore"):
        u2 = np.round(pc[:, 0] / pc[:, 2] * cam.fx + cam.cx)
        v2 = np.round(pc[:, 1] / pc[:, 2] * cam.fx + cam.cy)
    inside = np.isfinite(t) & (u2 >= 0) & (u2 < cam.width) & (v2 >= 0) & (v2 < cam.height)
    seen = np.zeros(len(t), bool)
    i = np.flatnonzero(inside)
    seen[i] = pc[i, 2] <= z2[v2[i].astype(int), u2[i].astype(int)] + 0.003
    return seen


# ---------------------------------------------------------------------------------------------- parts
def _part(name, rng, albedo):
    """The solids of one part in its own frame, resting on z = 0."""
    u = rng.uniform
    if name == "peg":
        r, length = u(0.003, 0.007), u(0.03, 0.09)
        return [Prim("cyl", (r, length / 2, 0.0), rot_y(np.pi / 2), (0, 0, r), albedo)]
    if name == "bar":
        w, h, length = u(0.006, 0.014), u(0.008, 0.02), u(0.03, 0.09)
        return [Prim("box", (length / 2, w / 2, h / 2), np.eye(3), (0, 0, h / 2), albedo)]
    if name == "ball":
        r = u(0.005, 0.009)
        return [Prim("sphere", (r,), np.eye(3), (0, 0, r), albedo)]
    if name == "cup":
        r, wall, h = u(0.012, 0.03), u(0.0015, 0.004), u(0.014, 0.035)
        return [Prim("cyl", (r, h / 2, r - wall), np.eye(3), (0, 0, h / 2), albedo),
                Prim("cyl", (r, 0.001, 0.0), np.eye(3), (0, 0, 0.001), albedo)]
    if name == "tube":
        r, wall, length = u(0.006, 0.014), u(0.001, 0.003), u(0.025, 0.07)
        return [Prim("cyl", (r, length / 2, r - wall), rot_y(np.pi / 2), (0, 0, r), albedo)]
    if name == "angle":
        length, width, t, flange = u(0.03, 0.08), u(0.015, 0.03), u(0.002, 0.005), u(0.012, 0.03)
        return [Prim("box", (length / 2, width / 2, t / 2), np.eye(3), (0, 0, t / 2), albedo),
                Prim("box", (length / 2, t / 2, flange / 2), np.eye(3), (0, width / 2 - t / 2, flange / 2), albedo)]
    if name == "channel":
        length, width, t, wall = u(0.03, 0.08), u(0.025, 0.045), u(0.002, 0.004), u(0.012, 0.025)
        return [Prim("box", (length / 2, width / 2, t / 2), np.eye(3), (0, 0, t / 2), albedo)] + [
            Prim("box", (length / 2, t / 2, wall / 2), np.eye(3), (0, s * (width / 2 - t / 2), wall / 2), albedo)
            for s in (-1, 1)]
    if name == "plate":
        a, b, t = u(0.02, 0.06), u(0.02, 0.06), u(0.0015, 0.005)
        return [Prim("box", (a / 2, b / 2, t / 2), np.eye(3), (0, 0, t / 2), albedo)]
    # block: too large for the gripper anywhere but perhaps at a corner
    a, b, h = u(0.035, 0.07), u(0.035, 0.07), u(0.02, 0.05)
    return [Prim("box", (a / 2, b / 2, h / 2), np.eye(3), (0, 0, h / 2), albedo)]


class HeightMap:
    """The top of everything placed so far, seen orthographically from above on a 2 mm grid."""

    def __init__(self, half_x, half_y, step=0.002):
        xs, ys = np.arange(-half_x, half_x, step), np.arange(-half_y, half_y, step)
        gx, gy = np.meshgrid(xs, ys)
        self.xs, self.ys, self.step = xs, ys, step
        self.origins = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 2.0)], axis=1)
        self.down = np.tile([0.0, 0.0, -1.0], (gx.size, 1))
        self.top = np.zeros(gx.size)

    def window(self, p):
        """`cast`'s window: the grid rays within the solid's bounding sphere, seen from above."""
        r, (x, y) = p.radius(), p.pos[:2]
        i0, i1 = np.searchsorted(self.xs, [x - r - self.step, x + r + self.step])
        j0, j1 = np.searchsorted(self.ys, [y - r - self.step, y + r + self.step])
        return (np.arange(j0, j1)[:, None] * len(self.xs) + np.arange(i0, i1)[None, :]).ravel()

    def footprint(self, prims):
        """Where on the grid the solids lie, and the height of their top there."""
        t, _, _ = cast(prims, self.origins, self.down, self.window)
        return np.isfinite(t), 2.0 - t

    def add(self, prims):
        """Raise the map to the top of the solids where they are higher."""
        hit, z = self.footprint(prims)
        self.top = np.where(hit, np.maximum(self.top, z), self.top)


# ---------------------------------------------------------------------------------------------- scene
def scene(seed, family=None, width=None, height=None, scale=1.0):
    """Render one scene: a dict of sensor depth and noise-free depth (metres, 0 = no reading), IR (uint8
    or uint16), each pixel's albedo, fx, depth unit and family. `scale` renders the same scene at that
    many times the resolution (and fx)."""
    rng = np.random.default_rng(seed)
    family = family or FAMILIES[rng.integers(len(FAMILIES))]
    width, height = width or int(rng.choice([640, 848])), height or 480
    fx = rng.uniform(420, 680)
    cam_h = rng.uniform(0.45, 0.9)
    unit = float(rng.choice(DEPTH_UNITS))
    cx, cy = (width - 1) / 2 + rng.uniform(-12, 12), (height - 1) / 2 + rng.uniform(-8, 8)
    # The same view at `scale` times the resolution (as a sensor's larger mode): more pixels, same scene.
    width, height, fx = round(width * scale), round(height * scale), fx * scale
    cx, cy = (cx + 0.5) * scale - 0.5, (cy + 0.5) * scale - 0.5
    # Camera frame: x right, y down, z forward; looking down at the floor z = 0, tilted a little.
    tilt = rot_x(rng.uniform(-0.12, 0.12)) @ rot_y(rng.uniform(-0.12, 0.12))
    cam_rot = tilt @ np.diag([1.0, -1.0, -1.0])
    cam_pos = np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), cam_h])
    view_x, view_y = width / fx * cam_h / 2, height / fx * cam_h / 2

    prims = [Prim("box", (5.0, 5.0, 0.5), np.eye(3), (0, 0, -0.5), rng.uniform(0.25, 0.7))]
    floor_z = 0.0
    if rng.random() < 0.65:  # a bin with vertical walls; otherwise parts lie on a table
        ix, iy = rng.uniform(0.45, 0.85) * view_x, rng.uniform(0.45, 0.85) * view_y
        wall_h, wall_t, floor_z = rng.uniform(0.03, 0.12), rng.uniform(0.004, 0.012), rng.uniform(0.0, 0.01)
        bin_rot, bin_pos = rot_z(rng.uniform(-0.25, 0.25)), np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), 0])
        alb = rng.uniform(0.1, 0.8)
        parts = [Prim("box", (ix + wall_t, iy + wall_t, floor_z / 2 + 1e-4), np.eye(3), (0, 0, floor_z / 2), alb)]
        for s in (-1, 1):
            parts.append(Prim("box", (wall_t / 2, iy + wall_t, wall_h / 2), np.eye(3), (s * (ix + wall_t / 2), 0, wall_h / 2), alb))
            parts.append(Prim("box", (ix + wall_t, wall_t / 2, wall_h / 2), np.eye(3), (0, s * (iy + wall_t / 2), wall_h / 2), alb))
        prims += [p.placed(bin_rot, bin_pos) for p in parts]
    else:
        ix, iy = 0.8 * view_x, 0.8 * view_y
        bin_rot, bin_pos = np.eye(3), np.zeros(3)

    hm = HeightMap(view_x * 1.3, view_y * 1.3)
    hm.top[:] = floor_z
    for _ in range(int(rng.integers(10, 36))):
        name = FAMILY_PARTS[family][rng.integers(len(FAMILY_PARTS[family]))]
        albedo = rng.uniform(0.04, 0.2) if rng.random() < 0.3 else rng.uniform(0.3, 0.95)
        local = _part(name, rng, albedo)
        yaw = rot_z(rng.uniform(0, np.pi))
        pos = bin_rot @ np.array([rng.uniform(-0.8, 0.8) * ix, rng.uniform(-0.8, 0.8) * iy, 0]) + bin_pos
        placed = [p.placed(yaw, pos) for p in local]
        hit, _ = hm.footprint(placed)
        support = hm.top[hit].max() if hit.any() else floor_z
        tip = np.eye(3)
        if support > floor_z + 0.002:  # resting on other parts: a little tipped
            tip = rot_z(rng.uniform(0, np.pi)) @ rot_x(rng.uniform(-0.2, 0.2))
        final = [p.placed(yaw @ tip, pos + np.array([0, 0, support])) for p in local]
        hm.add(final)
        prims += final

    cam = Camera(cam_rot, cam_pos, fx, cx, cy, width, height)
    rays_w = cam.rays()
    t, normal, albedo = cast(prims, cam.pos, rays_w, cam.window(cam.pos))  # t: camera-frame z (rays have z = 1)
    clean = np.where(np.isfinite(t), t, 0.0)
    seen = second_imager_sees(prims, cam, t)
    valid = seen & (clean > 0)

    # Disparity: noise and sub-pixel quantisation there (so depth noise grows with z²).
    disp = fx * BASELINE / np.maximum(clean, 1e-6)
    disp = np.round((disp + rng.normal(0, rng.uniform(0.04, 0.12), disp.shape)) * 32) / 32
    depth = np.where(valid, fx * BASELINE / np.maximum(disp, 1e-6), 0.0)

    cosang = np.abs(np.einsum("ij,ij->i", normal, rays_w / np.linalg.norm(rays_w, axis=1, keepdims=True)))
    depth[cosang < np.cos(np.radians(78))] = 0.0  # steep faces return nothing
    # Dark surfaces drop out in blobs.
    blob = _smooth(rng.random((height, width)), 3).ravel()
    dark = albedo < 0.2
    depth[dark & (blob < np.quantile(blob, 0.55))] = 0.0
    depth = depth.reshape(height, width)
    depth = _fatten(depth, rng)
    holes = rng.random((height, width)) < 0.002
    holes = holes | np.roll(holes, 1, 0) | np.roll(holes, 1, 1)
    depth[holes] = 0.0

    # IR: reflectance × shading, falling off with distance, optional projector dots, noise.
    shade = (albedo * cosang).reshape(height, width) * (cam_h / np.maximum(clean.reshape(height, width), 0.1)) ** 2
    if rng.random() < 0.5:
        dots = _smooth((rng.random((height, width)) < 0.04).astype(float), 1)
        shade = shade * (0.75 + 1.2 * dots)
    ir = shade * rng.uniform(150, 230) + rng.normal(0, 2.0, shade.shape)
    if rng.random() < 0.3:
        ir = np.clip(ir * 257, 0, 65535).astype(np.uint16)
    else:
        ir = np.clip(ir, 0, 255).astype(np.uint8)
    return {"depth": depth, "clean": clean.reshape(height, width), "ir": ir, "albedo": albedo.reshape(height, width),
            "fx": fx, "unit": unit,
            "family": family, "seed": int(seed)}


def _smooth(a, k):
    """Box blur of radius k (separable, edges wrap; only used on noise)."""
    out = a.copy()
    for axis in (0, 1):
        out = sum(np.roll(out, s, axis) for s in range(-k, k + 1)) / (2 * k + 1)
    return out


def _fatten(depth, rng):
    """Block matching's foreground fattening and flying pixels next to depth edges."""
    out = depth.copy()
    for shift in (1, -1, 2):
        near = np.roll(depth, shift, axis=1)
        edge = (near > 0) & (depth > 0) & (depth - near > 0.008)
        r = rng.random(depth.shape)
        out[edge & (r < 0.35)] = near[edge & (r < 0.35)]
        fly = edge & (r > 0.85)
        out[fly] = 0.5 * (near[fly] + depth[fly])
    return out


GENERATOR = "grasplab foreign renderer (training/grasplab_train/foreign.py)"


def write(s, out: Path, name: str, generator: str = GENERATOR):
    """The files `grasplab import` reads: depth, noise-free depth, IR and the scene's JSON (naming the
    `generator`)."""
    unit = s["unit"]
    for key, suffix in (("depth", "depth"), ("clean", "depth-clean")):
        units = np.clip(np.round(s[key] / unit), 0, 65535).astype(np.uint16)
        Image.fromarray(units).save(out / f"{name}.{suffix}.png")
    Image.fromarray(s["ir"]).save(out / f"{name}.ir.png")
    meta = {"depth_scale": unit, "fx": s["fx"], "family": s["family"], "seed": s["seed"], "generator": generator}
    (out / f"{name}.json").write_text(json.dumps(meta, indent=1))


def contact_sheet(scenes, path: Path, tile=(320, 240)):
    """Depth (near bright, no reading black) above IR for each scene, side by side, as one PNG."""
    sheet = Image.new("L", (tile[0] * len(scenes), tile[1] * 2))
    for i, s in enumerate(scenes):
        d = s["depth"]
        valid = d > 0
        lo, hi = (np.quantile(d[valid], [0.01, 0.99]) if valid.any() else (0.0, 1.0))
        grey = np.where(valid, 40 + 215 * np.clip((hi - d) / max(hi - lo, 1e-6), 0, 1), 0).astype(np.uint8)
        ir = s["ir"].astype(float) / (257.0 if s["ir"].dtype == np.uint16 else 1.0)
        for row, img in enumerate((grey, np.clip(ir, 0, 255).astype(np.uint8))):
            sheet.paste(Image.fromarray(img).resize(tile), (tile[0] * i, tile[1] * row))
    sheet.save(path)


def scene_arguments(description, families, default_seed) -> argparse.ArgumentParser:
    """The flags every scene generator here takes: where, how many, which seed and family, a contact sheet."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--seed", type=int, default=default_seed)
    ap.add_argument("--family", choices=families, help="one family (default: each scene draws one)")
    ap.add_argument("--contact-sheet", type=Path, help="also write the scenes' depth and IR side by side here")
    return ap


def write_scenes(args, families, prefix: str, generator: str, render):
    """Renders `args.scenes` scenes with `render(seed, family)` into `args.out` as PREFIX-SEED-NNN, printing a
    line for each, and the contact sheet if asked for."""
    args.out.mkdir(parents=True, exist_ok=True)
    shown = []
    for i in range(args.scenes):
        # One stream per (seed, scene, family): one family's scenes get other cameras than another's.
        family_index = families.index(args.family) + 1 if args.family else 0
        s = render(int(np.random.SeedSequence([args.seed, i, family_index]).generate_state(1)[0]), args.family)
        name = f"{prefix}-{args.seed}-{i:03d}"
        write(s, args.out, name, generator)
        if args.contact_sheet:
            shown.append(s)
        print(f"{name} ({s['family']}, fx {s['fx']:.0f}, unit {s['unit']}, {s['depth'].shape[1]}x{s['depth'].shape[0]}, "
              f"{100 * (s['depth'] == 0).mean():.0f}% no reading)", flush=True)
    if args.contact_sheet:
        contact_sheet(shown, args.contact_sheet)


def main():
    """The command line (module docs)."""
    ap = scene_arguments(__doc__.split("\n")[0], FAMILIES, 9000)
    ap.add_argument("--scale", type=float, default=1.0,
                    help="the same scenes at this many times the resolution and fx (e.g. 2: 1280×960)")
    args = ap.parse_args()
    write_scenes(args, FAMILIES, "foreign", GENERATOR, lambda seed, family: scene(seed, family, scale=args.scale))


if __name__ == "__main__":
    main()
