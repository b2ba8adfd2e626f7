/**
 * grasplab rectangle editor — a small object model in the style of Fabric.js.
 *
 * Three layers, from pure to DOM:
 *  1. geometry: plain functions on `{cx, cy, w, h, angle, winding}` (image pixels, radians) and on a
 *     viewport `{scale, tx, ty}` (screen = image · scale + t, in CSS pixels);
 *  2. `GraspRect`, `History`, `Emitter`, and `GraspCanvas`, which owns the objects, the selection, the shared
 *     viewport and the drag state machine — all DOM-free, so node's test runner can drive them;
 *  3. `CanvasView`, one per `<canvas>`, which draws and turns DOM events into `GraspCanvas` calls. Several views
 *     attached to one `GraspCanvas` show the same labels under the same viewport, and every change redraws all.
 *
 * Conventions (SPEC §1, §4): origin at the centre of the top-left pixel, x right, y down, so an angle grows
 * clockwise on screen. Corner 0 is the top-left corner in the rectangle's own frame, then 1, 2, 3 clockwise;
 * v0→v1 is the "width" edge and `angle` is its direction. Nothing here touches `document` or `window` at import.
 *
 * What a left press does (a UI choice the SPEC leaves open; docs/annotator.md): inside a label's outline it moves
 * the label, except within a thin band at the outline where the selected label's handles are; small labels get
 * fewer, smaller handles drawn outside their corners (as Fabric.js hides controls that do not fit); Alt+press
 * always moves. On empty image a drag draws a grasp along its closing axis; Space+drag or the middle button pans.
 * Moves, resizes and rotations stop at the image border, so a label never leaves the image.
 */

/** Smallest width/height (image px) a resize may produce; dragging past zero clamps here instead of flipping. */
export const MIN_SIZE = 2;
/** Side of a drawn resize handle, in screen px (handles keep their size whatever the zoom). */
export const HANDLE_SIZE = 9;
/** Side of the handles of a small label (short side under 2·HANDLE_SIZE on screen), drawn outside its corners. */
export const SMALL_HANDLE_SIZE = 6;
/** A press this far (screen px) inside the outline, or deeper, moves the label whatever handle is near. */
export const OUTLINE_BAND = 2;
/**
 * A grasp-sized new label, image px: `w` along the jaw (the plates, v0→v1), `h` across it along the closing axis.
 * Near the demo scenes' positives and the default gripper's plates at bin depth (2·d and d at ~14 px per d).
 */
export const DEFAULT_GRASP = Object.freeze({ w: 24, h: 12 });
/** Distance from a handle centre, in screen px, that still grabs it (a little over half the side: easy to hit). */
export const HANDLE_HIT = 7;
/** The same for a small label's handles. */
export const SMALL_HANDLE_HIT = 5;
/** Distance of the rotation handle above the top (v0→v1) edge, in screen px. */
export const ROTATE_OFFSET = 24;
/** Shift-rotation snaps to this step: 15°. */
export const SNAP_STEP = Math.PI / 12;
/** A press must travel this far (screen px) before it moves anything, so a click only selects. */
export const DRAG_THRESHOLD = 2;
/** A drag on empty image must be this long (screen px) to draw a label: a shorter one is a click. */
export const DRAW_THRESHOLD = 6;
/** Zoom limits (screen px per image px). */
export const MIN_SCALE = 0.05;
export const MAX_SCALE = 40;

const TAU = 2 * Math.PI;

// ---------------------------------------------------------------------------------------------------------------
// Geometry (pure)
// ---------------------------------------------------------------------------------------------------------------

/**
 * Wraps an angle into (-π, π], the range of `Math.atan2`, so a label's angle equals atan2 of its v0→v1 edge.
 * @param {number} a radians
 * @returns {number}
 */
export function normalizeAngle(a) {
  let r = a % TAU;
  if (r <= -Math.PI) r += TAU;
  else if (r > Math.PI) r -= TAU;
  return r;
}

/**
 * Rounds an angle to the nearest multiple of `step` (Shift-rotation).
 * @param {number} a radians
 * @param {number} [step] radians, 15° by default
 * @returns {number} in (-π, π]
 */
export function snapAngle(a, step = SNAP_STEP) {
  return normalizeAngle(Math.round(a / step) * step);
}

/**
 * The rectangle's own frame: `ux` along v0→v1, `uy` from v1 towards v2 (both unit vectors, image coordinates).
 * `winding` is +1 for the editor's clockwise corner order; -1 keeps a counter-clockwise order that came from the
 * server, so that loading and saving never reorders (or mirrors) someone's corners.
 * @param {{angle:number, winding?:number}} rect
 * @returns {{ux:[number,number], uy:[number,number]}}
 */
export function frame(rect) {
  const c = Math.cos(rect.angle);
  const s = Math.sin(rect.angle);
  const k = rect.winding === -1 ? -1 : 1;
  return { ux: [c, s], uy: [-s * k, c * k] };
}

/**
 * Maps a point of the rectangle's frame (origin at its centre) to image coordinates.
 * @returns {[number, number]}
 */
export function localToWorld(rect, lx, ly) {
  const { ux, uy } = frame(rect);
  return [rect.cx + ux[0] * lx + uy[0] * ly, rect.cy + ux[1] * lx + uy[1] * ly];
}

/**
 * Maps an image point into the rectangle's frame (inverse of `localToWorld`).
 * @returns {[number, number]}
 */
export function worldToLocal(rect, x, y) {
  const { ux, uy } = frame(rect);
  const dx = x - rect.cx;
  const dy = y - rect.cy;
  return [dx * ux[0] + dy * ux[1], dx * uy[0] + dy * uy[1]];
}

/**
 * The four corners in label order: 0 top-left of the rectangle's frame, then clockwise (for winding +1).
 * @param {{cx:number, cy:number, w:number, h:number, angle:number, winding?:number}} rect
 * @returns {[number, number][]}
 */
export function corners(rect) {
  const hw = rect.w / 2;
  const hh = rect.h / 2;
  return [
    localToWorld(rect, -hw, -hh),
    localToWorld(rect, hw, -hh),
    localToWorld(rect, hw, hh),
    localToWorld(rect, -hw, hh),
  ];
}

/**
 * Fits a rectangle to four corners in label order. Opposite edges are averaged so a quad that is only nearly a
 * rectangle (rounded coordinates) is fitted symmetrically; corner order and winding are kept.
 * @param {[number, number][]} points four `[x, y]`
 * @returns {{cx:number, cy:number, w:number, h:number, angle:number, winding:number}}
 */
export function rectFromPoints(points) {
  const [p0, p1, p2, p3] = points;
  const cx = (p0[0] + p1[0] + p2[0] + p3[0]) / 4;
  const cy = (p0[1] + p1[1] + p2[1] + p3[1]) / 4;
  const ex = (p1[0] - p0[0] + p2[0] - p3[0]) / 2; // the width edge, v0→v1
  const ey = (p1[1] - p0[1] + p2[1] - p3[1]) / 2;
  const fx = (p2[0] - p1[0] + p3[0] - p0[0]) / 2; // the height edge, v1→v2
  const fy = (p2[1] - p1[1] + p3[1] - p0[1]) / 2;
  return {
    cx,
    cy,
    w: Math.hypot(ex, ey),
    h: Math.hypot(fx, fy),
    angle: normalizeAngle(Math.atan2(ey, ex)),
    winding: ex * fy - ey * fx < 0 ? -1 : 1,
  };
}

/**
 * Resizes by dragging a handle to `point` (image px) while the opposite corner (or edge) stays where it was.
 * `hx`, `hy` ∈ {-1, 0, 1} name the handle in the rectangle's frame: (1, 1) is corner 2, (0, -1) the v0→v1 edge.
 * A drag past the anchor clamps the size to `minSize` rather than flipping, so corner order never changes.
 * @param {{cx:number, cy:number, w:number, h:number, angle:number, winding?:number}} rect the rectangle at drag start
 * @param {number} hx
 * @param {number} hy
 * @param {[number, number]} point where the handle is dragged to
 * @param {number} [minSize]
 * @returns {{cx:number, cy:number, w:number, h:number, angle:number, winding:number}}
 */
export function resizeRect(rect, hx, hy, point, minSize = MIN_SIZE) {
  const { ux, uy } = frame(rect);
  const [ax, ay] = localToWorld(rect, (-hx * rect.w) / 2, (-hy * rect.h) / 2);
  const dx = (point[0] - ax) * ux[0] + (point[1] - ay) * ux[1];
  const dy = (point[0] - ax) * uy[0] + (point[1] - ay) * uy[1];
  const w = hx ? Math.max(minSize, hx * dx) : rect.w;
  const h = hy ? Math.max(minSize, hy * dy) : rect.h;
  // With hx = 0 the anchor lies on the centre line, so the centre keeps its position along ux (same for hy).
  return {
    cx: ax + (ux[0] * hx * w) / 2 + (uy[0] * hy * h) / 2,
    cy: ay + (ux[1] * hx * w) / 2 + (uy[1] * hy * h) / 2,
    w,
    h,
    angle: rect.angle,
    winding: rect.winding === -1 ? -1 : 1,
  };
}

/**
 * Rotates about the centre by the angle the pointer swept since the drag began (no jump when the handle is
 * grabbed off-centre). With `snap`, the resulting angle is rounded to multiples of `SNAP_STEP`.
 * @param {{cx:number, cy:number, angle:number}} rect the rectangle at drag start
 * @param {[number, number]} from pointer at drag start (image px)
 * @param {[number, number]} to pointer now (image px)
 * @param {boolean} [snap]
 * @returns {number} the new angle in (-π, π]
 */
export function rotationAngle(rect, from, to, snap = false) {
  const a0 = Math.atan2(from[1] - rect.cy, from[0] - rect.cx);
  const a1 = Math.atan2(to[1] - rect.cy, to[0] - rect.cx);
  const a = rect.angle + (a1 - a0);
  return snap ? snapAngle(a) : normalizeAngle(a);
}

/**
 * The grasp a positive label stands for (SPEC §4): closing axis perpendicular to the longest edge, θ in [0, π),
 * and half its extent across the rectangle (the short side / 2). A square takes v0→v1 as its longest edge.
 * @param {{w:number, h:number, angle:number, winding?:number}} rect
 * @returns {{theta:number, half:number}}
 */
export function graspAxis(rect) {
  const { ux, uy } = frame(rect);
  const long = rect.w >= rect.h ? ux : uy;
  let theta = Math.atan2(long[1], long[0]) + Math.PI / 2;
  theta = ((theta % Math.PI) + Math.PI) % Math.PI;
  return { theta, half: Math.min(rect.w, rect.h) / 2 };
}

/**
 * The rectangle angle that gives `rect` the grasp orientation `theta` (what the info panel's θ field sets): it
 * rotates by the smallest turn modulo π, so the rectangle keeps its size and centre and the answer is exact.
 * @param {{w:number, h:number, angle:number, winding?:number}} rect
 * @param {number} theta radians, any value (200° means 20°)
 * @returns {number} the new `angle`, in (-π, π]
 */
export function angleForGraspTheta(rect, theta) {
  let turn = (theta - graspAxis(rect).theta) % Math.PI;
  if (turn > Math.PI / 2) turn -= Math.PI;
  else if (turn <= -Math.PI / 2) turn += Math.PI;
  return normalizeAngle(rect.angle + turn);
}

/**
 * The positive label a drag from `from` to `to` (image px) draws: the drag is the closing axis (its length the
 * opening, at least `MIN_SIZE`), `jaw` the extent along the plates. The jaw side is kept at least as long as the
 * opening so that the longest-edge rule of SPEC §4 reads the dragged axis back (graspAxis(r).theta = the drag's
 * direction modulo π). Corner order as `proposalRect`'s: v0→v1 along a plate.
 * @param {[number, number]} from
 * @param {[number, number]} to
 * @param {number} [jaw]
 * @returns {{cx:number, cy:number, w:number, h:number, angle:number, winding:number}}
 */
export function drawnGrasp(from, to, jaw = DEFAULT_GRASP.w) {
  const dx = to[0] - from[0];
  const dy = to[1] - from[1];
  const opening = Math.max(MIN_SIZE, Math.hypot(dx, dy));
  const theta = Math.atan2(dy, dx);
  return {
    cx: (from[0] + to[0]) / 2,
    cy: (from[1] + to[1]) / 2,
    w: Math.max(jaw, opening),
    h: opening,
    angle: normalizeAngle(theta - Math.PI / 2),
    winding: 1,
  };
}

/** The image's extent in image px: pixel i covers [i − ½, i + ½] (SPEC §1), as the server validates labels. */
function imageBox(width, height) {
  return { x0: -0.5, y0: -0.5, x1: width - 0.5, y1: height - 0.5 };
}

/** Labels kept inside the image stop this far (image px) inside its border, so that the rounding of the corners'
 * cos/sin never puts one a hair outside (479.50000000000006 would be refused). */
export const EDGE_MARGIN = 1e-6;

/** Axis-aligned bounds of a rectangle's corners. */
export function rectBounds(rect) {
  const pts = corners(rect);
  const xs = pts.map((p) => p[0]);
  const ys = pts.map((p) => p[1]);
  return { x0: Math.min(...xs), y0: Math.min(...ys), x1: Math.max(...xs), y1: Math.max(...ys) };
}

/**
 * Whether every corner lies in the image, as the server requires of a saved label (with `eps` image px of
 * rounding slack, inwards).
 */
export function insideImage(rect, width, height, eps = 1e-9) {
  const b = rectBounds(rect);
  const img = imageBox(width, height);
  return b.x0 >= img.x0 - eps && b.y0 >= img.y0 - eps && b.x1 <= img.x1 + eps && b.y1 <= img.y1 + eps;
}

/**
 * The centre that keeps `rect` inside the image with the least shift (a dragged label slides along the border);
 * a rectangle wider (taller) than the image is centred on that axis.
 * @returns {{cx:number, cy:number}}
 */
export function clampCenter(rect, width, height) {
  const b = rectBounds(rect);
  const img = imageBox(width, height);
  img.x0 += EDGE_MARGIN;
  img.y0 += EDGE_MARGIN;
  img.x1 -= EDGE_MARGIN;
  img.y1 -= EDGE_MARGIN;
  const shift = (lo, hi, min, max) => {
    if (hi - lo > max - min) return (min + max) / 2 - (lo + hi) / 2;
    if (lo < min) return min - lo;
    if (hi > max) return max - hi;
    return 0;
  };
  return { cx: rect.cx + shift(b.x0, b.x1, img.x0, img.x1), cy: rect.cy + shift(b.y0, b.y1, img.y0, img.y1) };
}

/**
 * For a resize or rotation that started inside the image: the furthest fraction t ∈ [0, 1] of the way from the
 * start (t = 0) to the pointer (t = 1) at which `make(t)` stays inside, by bisection (the edit stops at the border
 * rather than leaving the image).
 * @param {(t:number) => object} make the rectangle at fraction t
 * @returns {number}
 */
export function furthestInside(make, width, height, steps = 24) {
  if (insideImage(make(1), width, height, -EDGE_MARGIN)) return 1;
  let lo = 0;
  let hi = 1;
  for (let i = 0; i < steps; i++) {
    const mid = (lo + hi) / 2;
    if (insideImage(make(mid), width, height, -EDGE_MARGIN)) lo = mid;
    else hi = mid;
  }
  return lo;
}

/**
 * The image-px box a "fit" shows: the image, grown to hold every label (one left outside by older data or an
 * import is then still on screen).
 * @returns {{x0:number, y0:number, x1:number, y1:number}}
 */
export function contentBounds(width, height, rects = []) {
  const box = imageBox(width, height);
  for (const r of rects) {
    const b = rectBounds(r);
    box.x0 = Math.min(box.x0, b.x0);
    box.y0 = Math.min(box.y0, b.y0);
    box.x1 = Math.max(box.x1, b.x1);
    box.y1 = Math.max(box.y1, b.y1);
  }
  return box;
}

/**
 * The viewport showing the box `{x0, y0, x1, y1}` (image px) whole and centred in a `viewW`×`viewH` view.
 * @returns {{scale:number, tx:number, ty:number}}
 */
export function fitBox(box, viewW, viewH, margin = 4) {
  const bw = box.x1 - box.x0;
  const bh = box.y1 - box.y0;
  const fitted = Math.min((viewW - 2 * margin) / bw, (viewH - 2 * margin) / bh) || 1;
  const scale = Math.min(MAX_SCALE, Math.max(MIN_SCALE, fitted));
  return { scale, tx: viewW / 2 - ((box.x0 + box.x1) / 2) * scale, ty: viewH / 2 - ((box.y0 + box.y1) / 2) * scale };
}

/** Largest difference (radians, modulo π) between a proposal's θ and a label's grasp θ that still covers it. */
export const COVER_ANGLE = Math.PI / 9;

/**
 * The proposals no label already covers: a label covers a proposal when the proposal's centre lies inside it and
 * their grasp orientations differ by at most `COVER_ANGLE` modulo π. Negative labels count too: the annotator
 * has said that grasp is bad. So Predict on a labelled scene proposes only what is new.
 * @param {{x:number, y:number, theta:number}[]} proposals
 * @param {{cx:number, cy:number, w:number, h:number, angle:number, winding?:number}[]} rects
 * @returns {object[]} the uncovered proposals, in their order
 */
export function uncoveredProposals(proposals, rects, maxAngle = COVER_ANGLE) {
  return proposals.filter(
    (p) =>
      !rects.some((r) => {
        if (!containsPoint(r, p.x, p.y)) return false;
        const d = Math.abs(graspAxis(r).theta - p.theta) % Math.PI;
        return Math.min(d, Math.PI - d) <= maxAngle;
      }),
  );
}

/**
 * The label rectangle a model's grasp proposal `{x, y, theta, width_px}` stands for, such that `graspAxis` (and
 * the server's `RotatedRect::grasp_orientation`: perpendicular to the longest edge, SPEC §4) gives back `theta`.
 * So the long side runs along the jaw axis v = (−sin θ, cos θ): 2·width_px, the gripper's stroke (maximum
 * opening) at that depth; the short side, along the closing axis u, is width_px, the plate centre distance.
 * Corner order as Cornell's: v0→v1 (the `w` edge) lies along a plate, in the direction θ − π/2 ∈ [−π/2, π/2), so
 * that a grasp closing along y gives an axis-aligned rectangle at angle 0.
 * @param {{x:number, y:number, theta:number, width_px:number}} grasp
 * @returns {{cx:number, cy:number, w:number, h:number, angle:number, winding:number}}
 */
export function proposalRect(grasp) {
  const d = Number.isFinite(grasp.width_px) ? Math.max(MIN_SIZE, grasp.width_px) : MIN_SIZE;
  return { cx: grasp.x, cy: grasp.y, w: 2 * d, h: d, angle: normalizeAngle(grasp.theta - Math.PI / 2), winding: 1 };
}

/**
 * What the proposal overlay draws, in image px: `axis`, the closing axis through the centre, 2·width_px long
 * (the plates at maximum opening), and `bars`, one plate at each end of it, width_px long along the jaw axis
 * (plate width = plate centre distance = 0.02 m for the default gripper).
 * @param {{x:number, y:number, theta:number, width_px:number}} grasp
 * @returns {{axis:[[number, number], [number, number]], bars:[[number, number], [number, number]][]}}
 */
export function proposalSegments(grasp) {
  const u = [Math.cos(grasp.theta), Math.sin(grasp.theta)];
  const v = [-u[1], u[0]];
  const r = Math.max(0, grasp.width_px || 0);
  const b = r / 2;
  const at = (k, j) => [grasp.x + u[0] * k + v[0] * j, grasp.y + u[1] * k + v[1] * j];
  return {
    axis: [at(-r, 0), at(r, 0)],
    bars: [-1, 1].map((k) => [at(k * r, -b), at(k * r, b)]),
  };
}

/** Distance from point p to the segment a–b. */
function segmentDistance(p, a, b) {
  const dx = b[0] - a[0];
  const dy = b[1] - a[1];
  const len2 = dx * dx + dy * dy;
  const t = len2 ? Math.min(1, Math.max(0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2)) : 0;
  return Math.hypot(p[0] - a[0] - t * dx, p[1] - a[1] - t * dy);
}

/** Distance (screen px) from a screen point that still picks a proposal's closing-axis line. */
export const PROPOSAL_HIT = 5;

/**
 * The proposal whose closing-axis line passes nearest the screen point, within `tolerance` screen px.
 * @param {{x:number, y:number, theta:number, width_px:number}[]} proposals
 * @returns {number} its index, or -1
 */
export function hitProposal(proposals, vp, sx, sy, tolerance = PROPOSAL_HIT) {
  let best = -1;
  let bestDistance = tolerance;
  proposals.forEach((g, i) => {
    const [a, b] = proposalSegments(g).axis.map(([x, y]) => toScreen(vp, x, y));
    const d = segmentDistance([sx, sy], a, b);
    if (d < bestDistance || (best < 0 && d <= bestDistance)) {
      best = i;
      bestDistance = d;
    }
  });
  return best;
}

/**
 * The overlay colour of a model score in [0, 1]: magenta (unlikely) through blue to cyan (likely), hues well
 * apart from the labels' green and red, so a proposal never reads as a label.
 * @returns {string} a CSS colour
 */
export function scoreColor(score) {
  const s = Math.min(1, Math.max(0, Number.isFinite(score) ? score : 0));
  return `hsl(${Math.round(300 - 120 * s)}, 100%, 64%)`;
}

/**
 * True when the image point lies inside the rectangle, widened by `tolerance` image px on every side.
 */
export function containsPoint(rect, x, y, tolerance = 0) {
  const [lx, ly] = worldToLocal(rect, x, y);
  return Math.abs(lx) <= rect.w / 2 + tolerance && Math.abs(ly) <= rect.h / 2 + tolerance;
}

// ---------------------------------------------------------------------------------------------------------------
// Viewport (pure): screen = image · scale + t, CSS pixels relative to the canvas' top-left corner
// ---------------------------------------------------------------------------------------------------------------

/** @returns {[number, number]} screen coordinates of an image point */
export function toScreen(vp, x, y) {
  return [x * vp.scale + vp.tx, y * vp.scale + vp.ty];
}

/** @returns {[number, number]} image coordinates of a screen point */
export function toImage(vp, sx, sy) {
  return [(sx - vp.tx) / vp.scale, (sy - vp.ty) / vp.scale];
}

/**
 * Zooms by `factor` keeping the image point under the screen point `(sx, sy)` in place (wheel towards cursor).
 * @returns {{scale:number, tx:number, ty:number}}
 */
export function zoomAt(vp, sx, sy, factor) {
  const scale = Math.min(MAX_SCALE, Math.max(MIN_SCALE, vp.scale * factor));
  const k = scale / vp.scale;
  return { scale, tx: sx - (sx - vp.tx) * k, ty: sy - (sy - vp.ty) * k };
}

/**
 * The viewport that shows a whole `imgW`×`imgH` image centred in a `viewW`×`viewH` view. Pixel i covers
 * [i − ½, i + ½], so the image spans [−½, W − ½] and its middle is (W − 1) / 2.
 * @returns {{scale:number, tx:number, ty:number}}
 */
export function fitViewport(imgW, imgH, viewW, viewH, margin = 4) {
  const scale = Math.max(
    MIN_SCALE,
    Math.min((viewW - 2 * margin) / imgW, (viewH - 2 * margin) / imgH) || 1,
  );
  return { scale, tx: viewW / 2 - ((imgW - 1) / 2) * scale, ty: viewH / 2 - ((imgH - 1) / 2) * scale };
}

// ---------------------------------------------------------------------------------------------------------------
// Handles and hit tests (pure, in screen pixels so handles keep their size at every zoom)
// ---------------------------------------------------------------------------------------------------------------

/** The eight resize handles, named in the rectangle's own frame (t = the v0→v1 edge). */
export const HANDLES = Object.freeze([
  { name: 'tl', hx: -1, hy: -1 },
  { name: 'tr', hx: 1, hy: -1 },
  { name: 'br', hx: 1, hy: 1 },
  { name: 'bl', hx: -1, hy: 1 },
  { name: 't', hx: 0, hy: -1 },
  { name: 'r', hx: 1, hy: 0 },
  { name: 'b', hx: 0, hy: 1 },
  { name: 'l', hx: -1, hy: 0 },
]);

/**
 * Whether `rect` is small on screen: its short side is under two handle sides, so handles on its corners would
 * cover it. Small labels get `SMALL_HANDLE_SIZE` corner handles outside the corners and no edge handles.
 */
export function isSmall(rect, vp) {
  return Math.min(rect.w, rect.h) * vp.scale < 2 * HANDLE_SIZE;
}

/**
 * Screen positions of the handles of `rect`: resize handles `{name, hx, hy, x, y}` (edge handles are left out
 * when their edge is too short on screen to hold them beside the corners, and on small labels), their drawn
 * `size` and grab radius `hit`, and `rotate: {x, y, baseX, baseY}`, the rotation knob `ROTATE_OFFSET` px beyond
 * the middle of the v0→v1 edge. A small label's corner handles sit just outside its corners, so that every press
 * inside it moves it.
 */
export function handlePositions(rect, vp) {
  const small = isSmall(rect, vp);
  const size = small ? SMALL_HANDLE_SIZE : HANDLE_SIZE;
  const hit = small ? SMALL_HANDLE_HIT : HANDLE_HIT;
  const edgeRoom = 3 * HANDLE_SIZE;
  // The viewport is a uniform scale plus a shift, so image directions are screen directions.
  const { ux, uy } = frame(rect);
  const out = small ? size / 2 : 0;
  const handles = [];
  for (const h of HANDLES) {
    if (h.hx === 0 || h.hy === 0) {
      if (small) continue;
      if (h.hx === 0 && rect.w * vp.scale < edgeRoom) continue;
      if (h.hy === 0 && rect.h * vp.scale < edgeRoom) continue;
    }
    const [x, y] = toScreen(vp, ...localToWorld(rect, (h.hx * rect.w) / 2, (h.hy * rect.h) / 2));
    handles.push({
      ...h,
      x: x + out * (h.hx * ux[0] + h.hy * uy[0]),
      y: y + out * (h.hx * ux[1] + h.hy * uy[1]),
    });
  }
  const [baseX, baseY] = toScreen(vp, ...localToWorld(rect, 0, -rect.h / 2));
  const rotate = { x: baseX - uy[0] * ROTATE_OFFSET, y: baseY - uy[1] * ROTATE_OFFSET, baseX, baseY };
  return { handles, rotate, size, hit };
}

/**
 * How deep (screen px) a screen point lies inside `rect`'s outline: positive inside, 0 on it, negative outside.
 */
export function depthInside(rect, vp, sx, sy) {
  const [lx, ly] = worldToLocal(rect, ...toImage(vp, sx, sy));
  return Math.min(rect.w / 2 - Math.abs(lx), rect.h / 2 - Math.abs(ly)) * vp.scale;
}

/**
 * What a press at screen point `(sx, sy)` would grab on `rect`. Inside the outline, deeper than the outline band
 * (`OUTLINE_BAND`, or a third of the half short side on thin labels), is always the body: a press there moves
 * the label, whatever handle is near. On the band and outside, the handles (when asked for), then two px of
 * slack around the outline (thin boxes stay grabbable at low zoom).
 * @param {object} rect
 * @param {{scale:number, tx:number, ty:number}} vp
 * @param {number} sx
 * @param {number} sy
 * @param {boolean} [withHandles] test the handles too (only the selected rectangle shows them)
 * @returns {null | {type:'rotate'} | {type:'scale', hx:number, hy:number, name:string} | {type:'move'}}
 */
export function hitTest(rect, vp, sx, sy, withHandles = false) {
  const depth = depthInside(rect, vp, sx, sy);
  const band = Math.min(OUTLINE_BAND, (Math.min(rect.w, rect.h) * vp.scale) / 6);
  if (depth > band) return { type: 'move' };
  if (withHandles) {
    const { handles, rotate, hit } = handlePositions(rect, vp);
    if (Math.hypot(sx - rotate.x, sy - rotate.y) <= HANDLE_HIT) return { type: 'rotate' };
    // Corners come before edges in HANDLES, so a corner wins where the two overlap.
    for (const h of handles) {
      if (Math.hypot(sx - h.x, sy - h.y) <= hit) return { type: 'scale', hx: h.hx, hy: h.hy, name: h.name };
    }
  }
  return depth >= -2 ? { type: 'move' } : null;
}

/**
 * The CSS cursor for a hit: resize cursors follow the handle's direction on screen.
 * @returns {string}
 */
export function cursorFor(hit, rect) {
  if (!hit) return 'default';
  if (hit.type === 'move') return 'move';
  if (hit.type === 'rotate') return 'crosshair';
  const { ux, uy } = frame(rect);
  const dx = ux[0] * hit.hx + uy[0] * hit.hy;
  const dy = ux[1] * hit.hx + uy[1] * hit.hy;
  const octant = Math.round(Math.atan2(dy, dx) / (Math.PI / 4));
  return ['ew-resize', 'nwse-resize', 'ns-resize', 'nesw-resize'][((octant % 4) + 4) % 4];
}

// ---------------------------------------------------------------------------------------------------------------
// Object model
// ---------------------------------------------------------------------------------------------------------------

/** Label classes, as the API spells them. */
export const KINDS = Object.freeze(['positive', 'negative']);

/** A labelled rotated rectangle: centre, size, angle (radians), winding and class. */
export class GraspRect {
  /**
   * @param {{cx:number, cy:number, w:number, h:number, angle?:number, winding?:number, kind?:string}} props
   */
  constructor({ cx, cy, w, h, angle = 0, winding = 1, kind = 'positive' }) {
    this.cx = cx;
    this.cy = cy;
    this.w = w;
    this.h = h;
    this.angle = normalizeAngle(angle);
    this.winding = winding === -1 ? -1 : 1;
    this.kind = KINDS.includes(kind) ? kind : 'positive';
  }

  /** Builds one from an API label `{class, points}`. */
  static fromLabel(label) {
    return new GraspRect({ ...rectFromPoints(label.points), kind: label.class });
  }

  /** Updates any of cx, cy, w, h, angle, kind (unknown keys are ignored). */
  set(props) {
    for (const key of ['cx', 'cy', 'w', 'h', 'angle', 'kind']) {
      if (props[key] !== undefined) this[key] = props[key];
    }
    this.angle = normalizeAngle(this.angle);
    return this;
  }

  /** @returns {[number, number][]} corners in label order */
  corners() {
    return corners(this);
  }

  /** A plain, independent copy (what undo snapshots hold). */
  toJSON() {
    const { cx, cy, w, h, angle, winding, kind } = this;
    return { cx, cy, w, h, angle, winding, kind };
  }

  /**
   * The API's label shape: class, corners, centre, width = |v0v1|, height = |v1v2|, and `angle`, the direction of
   * v0→v1 as a line in [0, π) as the API reports it (README; the corners keep the edge's sense).
   */
  toLabel() {
    return {
      class: this.kind,
      points: this.corners(),
      center: [this.cx, this.cy],
      width: this.w,
      height: this.h,
      angle: ((this.angle % Math.PI) + Math.PI) % Math.PI,
    };
  }
}

/** Minimal event emitter: `on` returns an unsubscribe function. */
export class Emitter {
  #handlers = new Map();

  /** @param {string} name @param {(event:object) => void} fn */
  on(name, fn) {
    if (!this.#handlers.has(name)) this.#handlers.set(name, new Set());
    this.#handlers.get(name).add(fn);
    return () => this.off(name, fn);
  }

  off(name, fn) {
    this.#handlers.get(name)?.delete(fn);
  }

  emit(name, event = {}) {
    // Copy first: a handler may unsubscribe while we iterate.
    for (const fn of [...(this.#handlers.get(name) ?? [])]) fn(event);
  }
}

/**
 * Undo/redo as a stack of snapshots (whole label lists). `reset` sets the base state, `push` records a new
 * state after a change and drops the redo branch; `undo`/`redo` return the state to restore, or null.
 */
export class History {
  /** @param {number} [limit] snapshots kept; the oldest are dropped beyond it */
  constructor(limit = 200) {
    this.limit = limit;
    this.reset([]);
  }

  reset(state) {
    this.states = [state];
    this.index = 0;
  }

  push(state) {
    this.states.length = this.index + 1;
    this.states.push(state);
    if (this.states.length > this.limit) this.states.shift();
    this.index = this.states.length - 1;
  }

  get canUndo() {
    return this.index > 0;
  }

  get canRedo() {
    return this.index < this.states.length - 1;
  }

  undo() {
    return this.canUndo ? this.states[--this.index] : null;
  }

  redo() {
    return this.canRedo ? this.states[++this.index] : null;
  }
}

/**
 * The editor's "canvas": owns the rectangles, the selection, one viewport shared by every attached view, and the
 * drag state machine. Events (payloads carry `target` where there is one):
 *  - `object:added` (once per `add`, once per `addAll` with `targets`), `object:removed`, `object:modified`
 *    (once per finished drag, nudge or `modify`);
 *  - `object:moving`, `object:scaling`, `object:rotating` on every pointer move of a drag;
 *  - `selection:created`, `selection:updated`, `selection:cleared`;
 *  - `viewport:changed`;
 *  - `object:drawing` on every pointer move of a drag that draws a new label (`drag.preview` holds it);
 *  - `proposals:changed` when the model's proposal overlay is replaced, and `proposal:picked` (`index`,
 *    `proposal`) when one is clicked (a press and release without a drag; a drag from one draws).
 * `setObjects` (loading, undo) replaces the list without add/remove events: it is not a user edit.
 * Proposals are not objects: they cannot be selected or edited, only drawn, clicked and replaced.
 */
export class GraspCanvas extends Emitter {
  /** @param {{width?:number, height?:number}} [imageSize] */
  constructor({ width = 1, height = 1 } = {}) {
    super();
    /** @type {GraspRect[]} */
    this.objects = [];
    /** @type {GraspRect|null} */
    this.selected = null;
    this.viewport = { scale: 1, tx: 0, ty: 0 };
    this.imageWidth = width;
    this.imageHeight = height;
    /** @type {CanvasView[]} */
    this.views = [];
    /** The drag in progress, or null; views read it to draw the live angle. */
    this.drag = null;
    /** False until the user zooms or pans: until then a view resize re-fits the image. */
    this.viewportTouched = false;
    /** The model's grasp proposals `{x, y, theta, score, width_px}` (image px, radians), drawn over the image. */
    this.proposals = [];
    /** The class a drag on empty image draws. */
    this.drawKind = 'positive';
    /** True while Space is held: a left drag then pans (the page sets it from its key events). */
    this.spaceHeld = false;
    /** The pointer over a view, `{view, x, y}` in that view's screen px, or null when it is over none. */
    this.pointer = null;
  }

  /** Replaces the proposal overlay (an empty list clears it) and redraws. */
  setProposals(proposals) {
    this.proposals = [...proposals];
    this.emit('proposals:changed', { proposals: this.proposals });
    this.renderAll();
  }

  /** Sets the image size the viewport fits and the views draw. */
  setImageSize(width, height) {
    this.imageWidth = width;
    this.imageHeight = height;
  }

  /**
   * Attaches a `<canvas>` (browser only) and returns its view.
   * @param {HTMLCanvasElement} canvasEl
   * @param {string} name
   * @returns {CanvasView}
   */
  attach(canvasEl, name) {
    const view = new CanvasView(this, canvasEl, name);
    this.views.push(view);
    return view;
  }

  /** @returns {number} index of the selected rectangle, or -1 */
  get selectedIndex() {
    return this.selected ? this.objects.indexOf(this.selected) : -1;
  }

  /** Adds a rectangle on top and (by default) selects it. */
  add(obj, { select = true } = {}) {
    this.objects.push(obj);
    this.emit('object:added', { target: obj });
    if (select) this.setActive(obj);
    this.renderAll();
    return obj;
  }

  /** Adds several rectangles as one edit (one `object:added` with `targets`, so one undo step); selects the last. */
  addAll(objs, { select = true } = {}) {
    if (!objs.length) return objs;
    this.objects.push(...objs);
    this.emit('object:added', { target: objs[objs.length - 1], targets: objs });
    if (select) this.setActive(objs[objs.length - 1]);
    this.renderAll();
    return objs;
  }

  /** Moves `obj` (by the least shift) so that it lies inside the image; no event (callers emit their own). */
  keepInside(obj) {
    obj.set(clampCenter(obj, this.imageWidth, this.imageHeight));
    return obj;
  }

  /** Removes a rectangle; clears the selection first when it was selected. */
  remove(obj) {
    const i = this.objects.indexOf(obj);
    if (i < 0) return;
    if (this.selected === obj) this.setActive(null);
    this.objects.splice(i, 1);
    this.emit('object:removed', { target: obj });
    this.renderAll();
  }

  /**
   * Changes a rectangle's properties as one user edit (info panel, nudge) and emits `object:modified`.
   * Nothing is emitted when nothing changes, so an unchanged field never costs an undo step.
   * @returns {boolean} whether anything changed
   */
  modify(obj, props, action = 'edit') {
    const before = JSON.stringify(obj.toJSON());
    obj.set(props);
    if (JSON.stringify(obj.toJSON()) === before) return false;
    this.emit('object:modified', { target: obj, action });
    this.renderAll();
    return true;
  }

  /** Replaces all rectangles (scene load, undo/redo) and selects `selectIndex` if it exists. */
  setObjects(objects, selectIndex = -1) {
    this.drag = null;
    this.objects = objects;
    this.setActive(objects[selectIndex] ?? null);
    this.renderAll();
  }

  /** Selects `obj` (or nothing) and emits the matching selection event. */
  setActive(obj) {
    const previous = this.selected;
    if (previous === obj) return;
    this.selected = obj;
    if (!obj) this.emit('selection:cleared', { deselected: previous });
    else if (!previous) this.emit('selection:created', { target: obj });
    else this.emit('selection:updated', { target: obj, deselected: previous });
    this.renderAll();
  }

  /** Sets the shared viewport and redraws every view. */
  setViewport(vp, touched = true) {
    this.viewport = { scale: vp.scale, tx: vp.tx, ty: vp.ty };
    this.viewportTouched ||= touched;
    this.emit('viewport:changed', { viewport: this.viewport });
    this.renderAll();
  }

  /**
   * Fits the whole image, and every label even one outside it, into a `viewW`×`viewH` view and forgets earlier
   * zoom/pan.
   */
  fit(viewW, viewH) {
    this.viewportTouched = false;
    const box = contentBounds(this.imageWidth, this.imageHeight, this.objects);
    this.setViewport(fitBox(box, viewW, viewH), false);
  }

  /** Zooms the shared viewport about a screen point. */
  zoomAt(sx, sy, factor) {
    this.setViewport(zoomAt(this.viewport, sx, sy, factor));
  }

  /**
   * The rectangle and part under a screen point: the selected rectangle's handles first, then its body (so an
   * overlapped selection can still be dragged), then the topmost body.
   * @returns {{target: GraspRect, hit: object} | null}
   */
  findTarget(sx, sy) {
    const vp = this.viewport;
    if (this.selected) {
      const hit = hitTest(this.selected, vp, sx, sy, true);
      if (hit) return { target: this.selected, hit };
    }
    for (let i = this.objects.length - 1; i >= 0; i--) {
      const hit = hitTest(this.objects[i], vp, sx, sy, false);
      if (hit) return { target: this.objects[i], hit };
    }
    return null;
  }

  /**
   * What a left press at a screen point picks: the selected rectangle (handles, body) first, then a proposal's
   * line (the overlay is there to be clicked), then the topmost rectangle body.
   * @returns {{target: GraspRect, hit: object} | {proposal: number} | null}
   */
  pick(sx, sy) {
    const found = this.findTarget(sx, sy);
    if (found && found.target === this.selected) return found;
    const proposal = this.proposals.length ? hitProposal(this.proposals, this.viewport, sx, sy) : -1;
    return proposal >= 0 ? { proposal } : found;
  }

  /** The cursor a pointer at this screen point should show. */
  cursorAt(sx, sy) {
    if (this.drag?.mode === 'pan') return 'grabbing';
    if (this.drag?.mode === 'draw') return 'crosshair';
    if (this.drag) return cursorFor(this.drag.hit, this.drag.target);
    if (this.spaceHeld) return 'grab';
    const found = this.pick(sx, sy);
    if (found?.proposal !== undefined) return 'copy';
    return found ? cursorFor(found.hit, found.target) : 'crosshair';
  }

  /**
   * What an Alt+press moves: the selection when the press is on it or on one of its handles, else the topmost
   * rectangle under the point.
   * @returns {{target: GraspRect, hit: {type:'move'}} | null}
   */
  bodyAt(sx, sy) {
    const vp = this.viewport;
    if (this.selected && hitTest(this.selected, vp, sx, sy, true)) {
      return { target: this.selected, hit: { type: 'move' } };
    }
    const target = [...this.objects].reverse().find((r) => hitTest(r, vp, sx, sy, false));
    return target ? { target, hit: { type: 'move' } } : null;
  }

  /**
   * Starts a drag at a screen point. Left button: a handle of the selection resizes/rotates, a body selects and
   * moves (with Alt, any press on a body moves), a proposal is picked when released without moving, and empty
   * image (or a proposal, dragged) clears the selection and draws a new label. Middle button, or the left one
   * with Space held, pans.
   * @param {number} sx
   * @param {number} sy
   * @param {{button?:number, view?:string, alt?:boolean}} [opts]
   */
  pointerDown(sx, sy, { button = 0, view = null, alt = false } = {}) {
    const base = { startScreen: [sx, sy], startImage: toImage(this.viewport, sx, sy), view, started: false };
    if (button !== 0 || this.spaceHeld) {
      this.drag = { ...base, mode: 'pan', startViewport: { ...this.viewport } };
      return;
    }
    const found = alt ? this.bodyAt(sx, sy) : this.pick(sx, sy);
    if (!found || found.proposal !== undefined) {
      this.setActive(null);
      this.drag = { ...base, mode: 'draw', proposal: found?.proposal, preview: null };
      return;
    }
    const { target, hit } = found;
    this.setActive(target);
    const mode = hit.type;
    const drag = { ...base, mode, hit, target, start: target.toJSON() };
    drag.startInside = insideImage(drag.start, this.imageWidth, this.imageHeight, 1e-6);
    if (mode === 'scale') {
      // Keep the grab offset: the handle follows the pointer without jumping to it.
      const [hx, hy] = localToWorld(target, (hit.hx * target.w) / 2, (hit.hy * target.h) / 2);
      drag.grabOffset = [hx - base.startImage[0], hy - base.startImage[1]];
    }
    this.drag = drag;
  }

  /**
   * Continues the drag (or only reports the hover cursor when none is in progress). Moves slide along the image
   * border; resizes and rotations that started inside stop at it.
   * @param {number} sx
   * @param {number} sy
   * @param {{shift?:boolean}} [opts] Shift snaps rotation to 15°
   * @returns {string} the cursor to show
   */
  pointerMove(sx, sy, { shift = false } = {}) {
    const drag = this.drag;
    if (!drag) return this.cursorAt(sx, sy);
    const [sx0, sy0] = drag.startScreen;
    if (!drag.started && Math.hypot(sx - sx0, sy - sy0) < DRAG_THRESHOLD) return this.cursorAt(sx, sy);
    drag.started = true;
    if (drag.mode === 'pan') {
      const v = drag.startViewport;
      this.setViewport({ scale: v.scale, tx: v.tx + sx - sx0, ty: v.ty + sy - sy0 });
      return 'grabbing';
    }
    const p = toImage(this.viewport, sx, sy);
    const W = this.imageWidth;
    const H = this.imageHeight;
    if (drag.mode === 'draw') {
      if (Math.hypot(sx - sx0, sy - sy0) < DRAW_THRESHOLD) {
        drag.preview = null;
        this.renderAll();
        return 'crosshair';
      }
      const preview = drawnGrasp(drag.startImage, p);
      drag.preview = { ...preview, ...clampCenter(preview, W, H), kind: this.drawKind };
      this.emit('object:drawing', { preview: drag.preview, view: drag.view });
      this.renderAll();
      return 'crosshair';
    }
    const { target, start } = drag;
    let event;
    if (drag.mode === 'move') {
      const moved = { ...start, cx: start.cx + p[0] - drag.startImage[0], cy: start.cy + p[1] - drag.startImage[1] };
      target.set(clampCenter(moved, W, H));
      event = 'object:moving';
    } else if (drag.mode === 'scale') {
      const to = [p[0] + drag.grabOffset[0], p[1] + drag.grabOffset[1]];
      const from = localToWorld(start, (drag.hit.hx * start.w) / 2, (drag.hit.hy * start.h) / 2);
      const along = (t) => [from[0] + (to[0] - from[0]) * t, from[1] + (to[1] - from[1]) * t];
      const at = (t) => resizeRect(start, drag.hit.hx, drag.hit.hy, along(t));
      target.set(at(drag.startInside ? furthestInside(at, W, H) : 1));
      event = 'object:scaling';
    } else {
      const angle = rotationAngle(start, drag.startImage, p, shift);
      let turn = normalizeAngle(angle - start.angle);
      if (drag.startInside && !insideImage({ ...start, angle }, W, H)) {
        // Stop at the border; with Shift the turn drops to the last whole snap step that fits.
        turn *= furthestInside((t) => ({ ...start, angle: start.angle + turn * t }), W, H);
        if (shift) turn = Math.trunc(turn / SNAP_STEP) * SNAP_STEP;
      }
      target.set({ angle: start.angle + turn });
      event = 'object:rotating';
    }
    drag.changed = JSON.stringify(target.toJSON()) !== JSON.stringify(start);
    this.emit(event, { target, view: drag.view });
    this.renderAll();
    return this.cursorAt(sx, sy);
  }

  /**
   * Ends the drag; emits exactly one `object:modified` when the drag changed its rectangle, `object:added` when
   * it drew one, or `proposal:picked` when a proposal was pressed and released without a drag.
   */
  pointerUp() {
    const drag = this.drag;
    if (!drag) return;
    this.drag = null;
    const proposal = drag.proposal === undefined || drag.started ? undefined : this.proposals[drag.proposal];
    if (proposal) this.emit('proposal:picked', { index: drag.proposal, proposal, view: drag.view });
    if (drag.mode === 'draw' && drag.preview) {
      this.add(new GraspRect(drag.preview));
      return;
    }
    if (drag.changed) {
      const action = { move: 'drag', scale: 'scale', rotate: 'rotate' }[drag.mode];
      this.emit('object:modified', { target: drag.target, action, view: drag.view });
    }
    this.renderAll();
  }

  /**
   * Selects the next (`step` 1) or previous (-1) label, wrapping around; the first or last when none is selected.
   * @returns {GraspRect|null}
   */
  cycleSelection(step = 1) {
    const n = this.objects.length;
    if (!n) return null;
    const i = this.selectedIndex;
    const next = i < 0 ? (step > 0 ? 0 : n - 1) : (((i + step) % n) + n) % n;
    this.setActive(this.objects[next]);
    return this.selected;
  }

  /** Redraws every attached view (all of them show the same labels, so all change together). */
  renderAll() {
    for (const view of this.views) view.render();
  }
}

// ---------------------------------------------------------------------------------------------------------------
// DOM view (browser only: constructed by GraspCanvas.attach)
// ---------------------------------------------------------------------------------------------------------------

/** Drawing colours per class; fills are translucent so the image stays readable under the box. */
export const COLORS = Object.freeze({
  positive: { stroke: '#3ddc6f', fill: 'rgba(61, 220, 111, 0.14)' },
  negative: { stroke: '#ff5a5a', fill: 'rgba(255, 90, 90, 0.14)' },
});

const HALO = 'rgba(0, 0, 0, 0.7)';

/**
 * One `<canvas>` showing a background image and the shared labels under the shared viewport. It keeps its
 * backing store at device-pixel resolution, draws the image in image-pixel coordinates (with an optional
 * brightness/contrast filter), and draws labels and handles in screen pixels so lines and handles keep their size.
 */
export class CanvasView {
  /**
   * @param {GraspCanvas} owner
   * @param {HTMLCanvasElement} canvas
   * @param {string} name
   */
  constructor(owner, canvas, name) {
    this.owner = owner;
    this.canvas = canvas;
    this.name = name;
    this.ctx = canvas.getContext('2d');
    /** @type {CanvasImageSource|null} */
    this.image = null;
    this.placeholder = '';
    this.filter = { brightness: 1, contrast: 1 };
    this.width = 0; // CSS px
    this.height = 0;
    this.dpr = 1;
    // Older engines lack ctx.filter; a CSS filter on the element then brightens the labels too, but still works.
    this.canvasFilter = 'filter' in this.ctx;
    this.#listen();
    this.resize();
  }

  /** Sets the background image, or null with a short text to show instead (e.g. "no IR channel"). */
  setImage(image, placeholder = '') {
    this.image = image;
    this.placeholder = image ? '' : placeholder;
    this.render();
  }

  /** Brightness and contrast factors (1 = unchanged) applied to the image only. */
  setFilter({ brightness = 1, contrast = 1 }) {
    this.filter = { brightness, contrast };
    if (!this.canvasFilter) this.canvas.style.filter = this.#filterString();
    this.render();
  }

  /** Matches the backing store to the element's size; returns whether the size changed. */
  resize() {
    const rect = this.canvas.getBoundingClientRect();
    const dpr = globalThis.devicePixelRatio || 1;
    const changed = rect.width !== this.width || rect.height !== this.height || dpr !== this.dpr;
    this.width = rect.width;
    this.height = rect.height;
    this.dpr = dpr;
    this.canvas.width = Math.max(1, Math.round(rect.width * dpr));
    this.canvas.height = Math.max(1, Math.round(rect.height * dpr));
    this.render();
    return changed;
  }

  /**
   * Client (viewport) coordinates of an image point on this canvas — what a MouseEvent's clientX/clientY
   * would be over it.
   * @returns {{x:number, y:number, clientX:number, clientY:number}}
   */
  imageToClient(x, y) {
    const r = this.canvas.getBoundingClientRect();
    const [sx, sy] = toScreen(this.owner.viewport, x, y);
    return { x: r.left + sx, y: r.top + sy, clientX: r.left + sx, clientY: r.top + sy };
  }

  /** Draws image, labels, handles and the live rotation angle. */
  render() {
    const { ctx, dpr, owner } = this;
    const vp = owner.viewport;
    const W = owner.imageWidth;
    const H = owner.imageHeight;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);

    // Image layer in image coordinates; pixel i covers [i − ½, i + ½].
    ctx.setTransform(dpr * vp.scale, 0, 0, dpr * vp.scale, dpr * vp.tx, dpr * vp.ty);
    if (this.image) {
      ctx.imageSmoothingEnabled = vp.scale < 2; // show crisp pixels when zoomed in
      if (this.canvasFilter) ctx.filter = this.#filterString();
      ctx.drawImage(this.image, -0.5, -0.5, W, H);
      if (this.canvasFilter) ctx.filter = 'none';
    } else {
      ctx.fillStyle = '#15171a';
      ctx.fillRect(-0.5, -0.5, W, H);
    }

    // Overlay layer in CSS pixels.
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    if (!this.image) this.#drawFrame(vp, W, H);
    if (this.placeholder) this.#drawPlaceholder(); // under the labels, which matter more
    for (const p of owner.proposals) this.#drawProposal(p, vp); // under the labels too: those are the work
    for (const obj of owner.objects) this.#drawRect(obj, vp, obj === owner.selected);
    if (owner.drag?.mode === 'draw' && owner.drag.preview) this.#drawRect(owner.drag.preview, vp, true, true);
    if (owner.selected) this.#drawHandles(owner.selected, vp);
    if (owner.drag?.mode === 'rotate' && owner.drag.started) this.#drawAngle(owner.drag.target, vp);
  }

  #filterString() {
    return `brightness(${this.filter.brightness}) contrast(${this.filter.contrast})`;
  }

  #drawFrame(vp, W, H) {
    const [x0, y0] = toScreen(vp, -0.5, -0.5);
    const [x1, y1] = toScreen(vp, W - 0.5, H - 0.5);
    const ctx = this.ctx;
    ctx.strokeStyle = '#3a3f46';
    ctx.lineWidth = 1;
    ctx.setLineDash([4, 4]);
    ctx.strokeRect(x0, y0, x1 - x0, y1 - y0);
    ctx.setLineDash([]);
  }

  /** A label (or, `dashed`, the one a drag is drawing). */
  #drawRect(obj, vp, selected, dashed = false) {
    const ctx = this.ctx;
    const color = COLORS[obj.kind] ?? COLORS.positive;
    const pts = corners(obj).map(([x, y]) => toScreen(vp, x, y));
    ctx.setLineDash(dashed ? [5, 3] : []);
    ctx.beginPath();
    pts.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
    ctx.closePath();
    ctx.fillStyle = color.fill;
    ctx.fill();
    // A dark halo under the coloured line keeps green boxes visible on the green ground-truth overlay.
    const width = selected ? 2.5 : 1.75;
    ctx.lineWidth = width + 2;
    ctx.strokeStyle = HALO;
    ctx.stroke();
    ctx.lineWidth = width;
    ctx.strokeStyle = color.stroke;
    ctx.stroke();
    ctx.setLineDash([]);
    // A dot on corner 0 shows where the corner order starts (v0→v1 is a gripper plate in Cornell data).
    ctx.beginPath();
    ctx.arc(pts[0][0], pts[0][1], 2.5, 0, TAU);
    ctx.fillStyle = color.stroke;
    ctx.fill();
    if (obj.kind === 'positive') this.#drawGraspAxis(obj, vp, color.stroke);
  }

  /** The closing axis of a positive label, with short bars for the plates at both ends. */
  #drawGraspAxis(obj, vp, stroke) {
    const ctx = this.ctx;
    const { theta, half } = graspAxis(obj);
    const u = [Math.cos(theta), Math.sin(theta)];
    const [cx, cy] = toScreen(vp, obj.cx, obj.cy);
    const r = half * vp.scale;
    const bar = 6;
    ctx.beginPath();
    ctx.moveTo(cx - u[0] * r, cy - u[1] * r);
    ctx.lineTo(cx + u[0] * r, cy + u[1] * r);
    for (const k of [-1, 1]) {
      const ex = cx + k * u[0] * r;
      const ey = cy + k * u[1] * r;
      ctx.moveTo(ex + u[1] * bar, ey - u[0] * bar);
      ctx.lineTo(ex - u[1] * bar, ey + u[0] * bar);
    }
    ctx.lineWidth = 3.5;
    ctx.strokeStyle = HALO;
    ctx.stroke();
    ctx.lineWidth = 1.5;
    ctx.strokeStyle = stroke;
    ctx.stroke();
    ctx.beginPath();
    ctx.arc(cx, cy, 2, 0, TAU);
    ctx.fillStyle = stroke;
    ctx.fill();
  }

  /** A model proposal: its closing axis at full opening with both plates, coloured by score; a centre dot. */
  #drawProposal(p, vp) {
    const ctx = this.ctx;
    const { axis, bars } = proposalSegments(p);
    const [a, b] = axis.map(([x, y]) => toScreen(vp, x, y));
    ctx.beginPath();
    ctx.moveTo(...a);
    ctx.lineTo(...b);
    // Plates keep a few screen px even when zoomed far out, so the ends stay readable.
    const v = [-Math.sin(p.theta), Math.cos(p.theta)];
    const half = Math.max(4, ((p.width_px || 0) / 2) * vp.scale);
    for (const bar of bars) {
      const [mx, my] = toScreen(vp, (bar[0][0] + bar[1][0]) / 2, (bar[0][1] + bar[1][1]) / 2);
      ctx.moveTo(mx - v[0] * half, my - v[1] * half);
      ctx.lineTo(mx + v[0] * half, my + v[1] * half);
    }
    ctx.lineCap = 'round';
    ctx.lineWidth = 4;
    ctx.strokeStyle = HALO;
    ctx.stroke();
    ctx.lineWidth = 2;
    ctx.strokeStyle = scoreColor(p.score);
    ctx.stroke();
    ctx.lineCap = 'butt';
    const [cx, cy] = toScreen(vp, p.x, p.y);
    ctx.beginPath();
    ctx.arc(cx, cy, 2.5, 0, TAU);
    ctx.fillStyle = scoreColor(p.score);
    ctx.fill();
  }

  #drawHandles(obj, vp) {
    const ctx = this.ctx;
    const { handles, rotate, size } = handlePositions(obj, vp);
    ctx.lineWidth = 1;
    ctx.strokeStyle = '#111';
    ctx.fillStyle = '#f2f2f2';
    ctx.beginPath();
    ctx.moveTo(rotate.baseX, rotate.baseY);
    ctx.lineTo(rotate.x, rotate.y);
    ctx.strokeStyle = '#f2f2f2';
    ctx.stroke();
    ctx.strokeStyle = '#111';
    const s = size;
    for (const h of handles) {
      ctx.fillRect(h.x - s / 2, h.y - s / 2, s, s);
      ctx.strokeRect(h.x - s / 2, h.y - s / 2, s, s);
    }
    ctx.beginPath();
    ctx.arc(rotate.x, rotate.y, s / 2 + 1, 0, TAU);
    ctx.fill();
    ctx.stroke();
  }

  /** The live grasp θ (SPEC §2, degrees in [0, 180), as the info panel shows it) beside the knob while rotating. */
  #drawAngle(obj, vp) {
    const ctx = this.ctx;
    const { rotate } = handlePositions(obj, vp);
    const text = `θ ${((graspAxis(obj).theta * 180) / Math.PI).toFixed(1)}°`;
    ctx.font = '12px system-ui, sans-serif';
    const w = ctx.measureText(text).width + 10;
    const x = Math.min(Math.max(2, rotate.x + 12), this.width - w - 2);
    const y = Math.min(Math.max(2, rotate.y - 22), this.height - 20);
    ctx.fillStyle = 'rgba(0, 0, 0, 0.75)';
    ctx.fillRect(x, y, w, 18);
    ctx.fillStyle = '#fff';
    ctx.textBaseline = 'middle';
    ctx.fillText(text, x + 5, y + 9);
  }

  /** Why there is no image, in a pill at the top of the view (the middle is where labels usually are). */
  #drawPlaceholder() {
    const ctx = this.ctx;
    ctx.font = '13px system-ui, sans-serif';
    const w = ctx.measureText(this.placeholder).width + 16;
    const x = (this.width - w) / 2;
    ctx.fillStyle = 'rgba(42, 46, 51, 0.9)';
    ctx.fillRect(x, 10, w, 22);
    ctx.fillStyle = '#c3c8ce';
    ctx.textBaseline = 'middle';
    ctx.fillText(this.placeholder, x + 8, 21);
  }

  #point(e) {
    const r = this.canvas.getBoundingClientRect();
    return [e.clientX - r.left, e.clientY - r.top];
  }

  #listen() {
    const el = this.canvas;
    const owner = this.owner;
    el.addEventListener('pointerdown', (e) => {
      if (e.button !== 0 && e.button !== 1) return;
      e.preventDefault();
      // Leave a focused input (its change event applies it) so keyboard shortcuts reach the editor.
      const active = el.ownerDocument.activeElement;
      if (active && active !== el.ownerDocument.body && typeof active.blur === 'function') active.blur();
      try {
        el.setPointerCapture(e.pointerId); // the drag keeps going when the pointer leaves the canvas
      } catch {
        // synthetic events (tests) have no active pointer to capture; the drag still works inside the canvas
      }
      owner.pointerDown(...this.#point(e), { button: e.button, view: this.name, alt: e.altKey });
      el.style.cursor = owner.cursorAt(...this.#point(e));
    });
    el.addEventListener('pointermove', (e) => {
      owner.pointer = { view: this.name, x: this.#point(e)[0], y: this.#point(e)[1] };
      el.style.cursor = owner.pointerMove(...this.#point(e), { shift: e.shiftKey });
    });
    // Where `1`/`2` put a new label: only while the pointer is over a view.
    el.addEventListener('pointerleave', () => {
      if (owner.pointer?.view === this.name) owner.pointer = null;
    });
    const end = (e) => {
      if (el.hasPointerCapture?.(e.pointerId)) el.releasePointerCapture(e.pointerId);
      owner.pointerUp();
      el.style.cursor = owner.cursorAt(...this.#point(e));
    };
    el.addEventListener('pointerup', end);
    el.addEventListener('pointercancel', end);
    // Middle-button autoscroll would fight the pan.
    el.addEventListener('mousedown', (e) => e.button === 1 && e.preventDefault());
    el.addEventListener('contextmenu', (e) => e.preventDefault());
    el.addEventListener(
      'wheel',
      (e) => {
        e.preventDefault();
        const lines = e.deltaMode === 1 ? 16 : e.deltaMode === 2 ? 400 : 1;
        owner.zoomAt(...this.#point(e), Math.exp(-e.deltaY * lines * 0.0015));
      },
      { passive: false },
    );
  }
}
