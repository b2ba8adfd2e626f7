"""A stereo depth sensor that matches: a dot projector, two IR images and block matching with its checks.

Every other sensor model here writes down where a stereo sensor loses its readings (shadows, dark surfaces,
steep faces, edges) and takes them away by rule. This one does not: it forms the two IR images an active stereo
camera (RealSense D400-like) sees, with a random dot pattern thrown from the first imager's position, and finds
depth the way such a camera does, by matching windows along the rows. The holes are wherever matching fails:
too little texture (dark surfaces, where the dots drown in the imagers' noise), no unique best match, the two
directions disagreeing (occlusions, steep faces, thin parts), the search range's ends. Its edge artefacts are
a matcher's too: windows straddling a depth edge fatten the nearer surface. So a network trained on the rules
meets a sensor they were not written from (docs/spec.md §9, "A sensor that matches").

The images: `I = gain · r · (ambient + projector · P · (0.5 m / z)²) + noise`, with r the surface's shaded
grey from the renderer (a stand-in for reflectance at the projector's wavelength), P the dot pattern, and the
noise shot-like plus a read floor, quantised to 8 bits. The first imager sees P where it points (the projector
sits at its centre, so it casts no shadow it could see); the second sees P where its own ray meets the surface
seen from the first, and none where the projector's light does not reach. Matching is zero-mean normalised
cross-correlation (ZNCC) over (2r+1)² windows, integer disparities, a parabola for the sub-pixel part
(quantised to 1/16 px), then: texture (the first image's window deviation), score, uniqueness against the best
match away from the winner, and left-right consistency within one pixel.
"""

import numpy as np

SUBPIXEL = 16  # sub-pixel steps of a disparity, as the D400 family reports them


def box_mean(a, r):
    """The mean over the (2r+1)² window around each pixel, the image's edges repeated outwards."""
    p = np.pad(a.astype(np.float64), r, mode="edge")
    s = np.zeros((p.shape[0] + 1, p.shape[1] + 1))
    s[1:, 1:] = p.cumsum(0).cumsum(1)
    n = 2 * r + 1
    return (s[n:, n:] - s[:-n, n:] - s[n:, :-n] + s[:-n, :-n]) / (n * n)


def dot_pattern(rng, height, width, density):
    """The projector's random dots on the first imager's pixel grid at twice its resolution (a dot is about
    one pixel across, softened), as a sampler of sub-pixel positions."""
    hi = (rng.random((2 * height + 4, 2 * width + 4)) < density / 4).astype(np.float64)
    hi = np.clip(box_mean(hi, 1) * 9 * 0.6 + hi * 0.4, 0, 1)

    def sample(u, v):
        """P at first-imager pixel coordinates (u, v) (arrays), bilinear; 0 outside the pattern."""
        x, y = 2 * u + 2, 2 * v + 2
        inside = (x >= 0) & (x < hi.shape[1] - 1) & (y >= 0) & (y < hi.shape[0] - 1)
        x, y = np.clip(x, 0, hi.shape[1] - 1.001), np.clip(y, 0, hi.shape[0] - 1.001)
        x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
        fx, fy = x - x0, y - y0
        val = (hi[y0, x0] * (1 - fx) * (1 - fy) + hi[y0, x0 + 1] * fx * (1 - fy)
               + hi[y0 + 1, x0] * (1 - fx) * fy + hi[y0 + 1, x0 + 1] * fx * fy)
        return np.where(inside, val, 0.0)

    return sample


def ir_pair(rng, first, second, grey_first, grey_second, fx, baseline):
    """The two IR images (float, 0..255) the imagers see: `first`/`second` are their z-buffers (metres, 0 where
    nothing), `grey_*` their shaded renders (0..255), the second imager `baseline` to the first's right."""
    height, width = first.shape
    pattern = dot_pattern(rng, height, width, rng.uniform(0.15, 0.35))
    ambient, projector, gain = rng.uniform(0.05, 0.4), rng.uniform(0.6, 1.4), rng.uniform(0.8, 1.2)
    read_noise, shot = rng.uniform(1.0, 2.5), rng.uniform(0.02, 0.08)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)

    def form(grey, z, lit):
        r = grey / 255.0
        fall = (0.5 / np.maximum(z, 0.1)) ** 2
        signal = 255 * gain * r * (ambient + projector * lit * fall)
        noisy = signal + rng.normal(0, 1, signal.shape) * np.sqrt(read_noise**2 + shot * signal)
        return np.clip(np.round(noisy), 0, 255)

    left = form(grey_first, first, pattern(u, v))
    # The second imager's pixel (u, v) at depth z lies at u + fx·b/z in the first imager, where the dots are;
    # lit only if the projector (at the first imager) sees that very point.
    z2 = np.where(second > 0, second, np.inf)
    u1 = u + fx * baseline / z2
    col = np.clip(np.round(u1), 0, width - 1).astype(np.int64)
    seen = (second > 0) & (u1 < width) & (np.abs(first[v.astype(np.int64), col] - second) < 0.003 + 0.01 * second)
    right = form(grey_second, second, np.where(seen, pattern(np.where(seen, u1, 0), v), 0.0))
    return left, right


def match(left, right, d_min, d_max, radius=3, texture=2.0, score=0.5, uniqueness=0.9):
    """Disparity (px, 0 = no reading) of each first-imager pixel by ZNCC block matching in [d_min, d_max],
    and why each lost pixel was lost: the dict of boolean masks `range`, `texture`, `score`, `unique`, `lr`.
    `uniqueness`: the best match's cost (1 − ZNCC) must stay below this share of the best one ≥ 2 px away."""
    height, width = left.shape
    mu_l, mu_r = box_mean(left, radius), box_mean(right, radius)
    sd_l = np.sqrt(np.maximum(box_mean(left * left, radius) - mu_l**2, 0))
    sd_r = np.sqrt(np.maximum(box_mean(right * right, radius) - mu_r**2, 0))
    disparities = np.arange(d_min, d_max + 1)
    cost = np.full((height, width, len(disparities)), 2.0, dtype=np.float32)
    for k, d in enumerate(disparities):
        if d + radius >= width:
            continue
        shifted = np.zeros_like(right)
        shifted[:, d:] = right[:, : width - d]
        cross = box_mean(left * shifted, radius)
        c = np.zeros((height, width))
        c[:, d:] = cross[:, d:] - mu_l[:, d:] * mu_r[:, : width - d]
        denom = sd_l[:, d:] * sd_r[:, : width - d]
        zncc = np.where(denom > 1e-6, c[:, d:] / np.maximum(denom, 1e-6), -1.0)
        valid = np.arange(d, width) - d - radius >= 0  # the window lies inside the second image
        cost[:, d:, k] = np.where(valid[None, :], 1.0 - zncc, 2.0)
    best = cost.argmin(axis=2)
    rows, cols = np.mgrid[0:height, 0:width]
    c0 = cost[rows, cols, best]
    inner = (best > 0) & (best < len(disparities) - 1)
    cm = cost[rows, cols, np.clip(best - 1, 0, None)].astype(np.float64)
    cp = cost[rows, cols, np.clip(best + 1, None, len(disparities) - 1)].astype(np.float64)
    curve = cm - 2 * c0 + cp
    sub = np.where(inner & (curve > 1e-9), 0.5 * (cm - cp) / np.maximum(curve, 1e-9), 0.0)
    disp = disparities[best] + np.clip(sub, -0.5, 0.5)
    disp = np.round(disp * SUBPIXEL) / SUBPIXEL
    # Left-right: the second image's own best match for the pixel it was matched to must point back.
    right_best = np.full((height, width), -1, dtype=np.int64)
    right_cost = np.full((height, width), 3.0, dtype=np.float32)
    for k, d in enumerate(disparities):
        if d >= width:
            continue
        c = cost[:, d:, k]  # first-imager pixel u = u' + d for second-imager pixel u'
        better = c < right_cost[:, : width - d]
        right_cost[:, : width - d] = np.where(better, c, right_cost[:, : width - d])
        right_best[:, : width - d] = np.where(better, k, right_best[:, : width - d])
    # The second-best cost away from the winner's ±1 neighbourhood (the volume is not needed after this, so
    # it is masked in place rather than copied).
    for off in (-1, 0, 1):
        cost[rows, cols, np.clip(best + off, 0, len(disparities) - 1)] = 3.0
    second = cost.min(axis=2)
    partner = np.clip(cols - disparities[best], 0, width - 1)
    back = right_best[rows, partner]
    lost = {
        "range": ~inner,
        "texture": sd_l < texture,
        "score": c0 > 1.0 - score,
        "unique": c0 > uniqueness * second,
        "lr": (back < 0) | (np.abs(back - best) > 1),
    }
    bad = np.zeros((height, width), dtype=bool)
    for m in lost.values():
        bad |= m
    return np.where(bad, 0.0, disp), lost


def sensor_depth(rng, first, second, grey_first, grey_second, fx, baseline):
    """Depth (metres, 0 = no reading) from matching the IR pair the scene gives, the first imager's IR image
    (uint8), and why readings were lost. The matcher's settings are drawn per scene."""
    left, right = ir_pair(rng, first, second, grey_first, grey_second, fx, baseline)
    seen = first[first > 0]
    d_lo = int(np.floor(fx * baseline / seen.max())) - 4
    d_hi = int(np.ceil(fx * baseline / seen.min())) + 4
    radius = int(rng.choice([2, 3, 4]))
    disp, lost = match(left, right, max(d_lo, 1), d_hi, radius=radius, texture=rng.uniform(1.5, 3.0),
                       score=rng.uniform(0.4, 0.6), uniqueness=rng.uniform(0.85, 0.95))
    depth = np.where(disp > 0, fx * baseline / np.maximum(disp, 1e-6), 0.0)
    return depth, left.astype(np.uint8), lost
