// Pure geometry and the DOM-free state machine of static/editor.js: run with `node --test static/tests/`.
import test from 'node:test';
import assert from 'node:assert/strict';

import {
  GraspCanvas,
  GraspRect,
  History,
  HANDLE_HIT,
  MIN_SIZE,
  ROTATE_OFFSET,
  corners,
  fitViewport,
  graspAxis,
  handlePositions,
  hitTest,
  normalizeAngle,
  rectFromPoints,
  resizeRect,
  rotationAngle,
  snapAngle,
  toImage,
  toScreen,
  zoomAt,
} from '../editor.js';

const EPS = 1e-9;
const deg = (d) => (d * Math.PI) / 180;

function near(actual, expected, eps = 1e-6, msg = '') {
  assert.ok(Math.abs(actual - expected) <= eps, `${msg} expected ${expected}, got ${actual}`);
}

function nearPoint(actual, expected, eps = 1e-6, msg = '') {
  near(actual[0], expected[0], eps, `${msg} x:`);
  near(actual[1], expected[1], eps, `${msg} y:`);
}

/** Signed area of the corner polygon: positive = clockwise on screen (y down). */
function signedArea(pts) {
  let a = 0;
  for (let i = 0; i < 4; i++) {
    const [x0, y0] = pts[i];
    const [x1, y1] = pts[(i + 1) % 4];
    a += x0 * y1 - x1 * y0;
  }
  return a / 2;
}

test('corners of an axis-aligned rectangle start top-left and go clockwise', () => {
  const pts = corners({ cx: 100, cy: 50, w: 60, h: 30, angle: 0 });
  assert.deepEqual(pts, [
    [70, 35],
    [130, 35],
    [130, 65],
    [70, 65],
  ]);
  assert.ok(signedArea(pts) > 0);
});

test('corners of a rotated rectangle: v0→v1 has the angle and the width, v1→v2 the height', () => {
  const rect = { cx: 10, cy: 20, w: 40, h: 10, angle: deg(30) };
  const [p0, p1, p2, p3] = corners(rect);
  near(Math.atan2(p1[1] - p0[1], p1[0] - p0[0]), deg(30));
  near(Math.hypot(p1[0] - p0[0], p1[1] - p0[1]), 40);
  near(Math.hypot(p2[0] - p1[0], p2[1] - p1[1]), 10);
  nearPoint([(p0[0] + p2[0]) / 2, (p0[1] + p2[1]) / 2], [10, 20]);
  nearPoint([(p1[0] + p3[0]) / 2, (p1[1] + p3[1]) / 2], [10, 20]);
});

test('rectFromPoints inverts corners, keeping corner order', () => {
  for (const angle of [0, deg(17), deg(-100), deg(179), Math.PI]) {
    const rect = { cx: 321.5, cy: 200.25, w: 55, h: 21, angle };
    const pts = corners(rect);
    const back = rectFromPoints(pts);
    near(back.cx, rect.cx);
    near(back.cy, rect.cy);
    near(back.w, rect.w);
    near(back.h, rect.h);
    near(normalizeAngle(back.angle - angle), 0);
    assert.equal(back.winding, 1);
    corners(back).forEach((p, i) => nearPoint(p, pts[i]));
  }
});

test('a counter-clockwise label round-trips without reordering or mirroring its corners', () => {
  const ccw = [
    [10, 10],
    [10, 40],
    [70, 40],
    [70, 10],
  ];
  const rect = rectFromPoints(ccw);
  assert.equal(rect.winding, -1);
  near(rect.w, 30);
  near(rect.h, 60);
  corners(rect).forEach((p, i) => nearPoint(p, ccw[i]));
  const label = GraspRect.fromLabel({ class: 'negative', points: ccw }).toLabel();
  assert.equal(label.class, 'negative');
  label.points.forEach((p, i) => nearPoint(p, ccw[i]));
});

test('toLabel gives the API shape: width |v0v1|, height |v1v2|, angle of v0→v1 as a line in [0, π)', () => {
  const r = new GraspRect({ cx: 50, cy: 60, w: 60, h: 30, angle: deg(200), kind: 'positive' });
  const l = r.toLabel();
  assert.deepEqual(Object.keys(l).sort(), ['angle', 'center', 'class', 'height', 'points', 'width']);
  const [p0, p1, p2] = l.points;
  near(l.width, Math.hypot(p1[0] - p0[0], p1[1] - p0[1]));
  near(l.height, Math.hypot(p2[0] - p1[0], p2[1] - p1[1]));
  // atan2 of v0→v1 is −160°; as a line that is 20°, as the API reports it.
  near(Math.atan2(p1[1] - p0[1], p1[0] - p0[0]), deg(-160));
  near(l.angle, deg(20));
  assert.deepEqual(l.center, [50, 60]);
});

test('corner resize keeps the opposite corner fixed, also rotated', () => {
  const rect = { cx: 200, cy: 150, w: 80, h: 40, angle: deg(35), winding: 1 };
  const before = corners(rect);
  // Drag corner 2 (bottom-right, hx = hy = 1) somewhere; corner 0 must not move.
  const out = resizeRect(rect, 1, 1, [260, 230]);
  const after = corners(out);
  nearPoint(after[0], before[0], 1e-9, 'corner 0');
  nearPoint(after[2], [260, 230], 1e-6, 'dragged corner follows the pointer when the result is a rectangle');
  near(out.angle, rect.angle);
  // And each of the four corners anchors its opposite.
  const byHandle = { '-1,-1': 2, '1,-1': 3, '1,1': 0, '-1,1': 1 };
  for (const [key, anchor] of Object.entries(byHandle)) {
    const [hx, hy] = key.split(',').map(Number);
    const res = corners(resizeRect(rect, hx, hy, [190, 120]));
    nearPoint(res[anchor], before[anchor], 1e-9, `handle ${key}`);
  }
});

test('edge resize keeps the opposite edge fixed and leaves the other size alone', () => {
  const rect = { cx: 100, cy: 100, w: 60, h: 30, angle: deg(-20), winding: 1 };
  const before = corners(rect);
  // Right edge (hx = 1, hy = 0): corners 0 and 3 stay, height is unchanged.
  const out = resizeRect(rect, 1, 0, [180, 40]);
  const after = corners(out);
  nearPoint(after[0], before[0]);
  nearPoint(after[3], before[3]);
  near(out.h, 30);
  assert.ok(out.w > 60);
  // Top edge (hy = -1): corners 2 and 3 stay, width unchanged.
  const top = corners(resizeRect(rect, 0, -1, [100, 50]));
  nearPoint(top[2], before[2]);
  nearPoint(top[3], before[3]);
  near(resizeRect(rect, 0, -1, [100, 50]).w, 60);
});

test('resizing past zero clamps to the minimum size and never flips the corner order', () => {
  const rect = { cx: 50, cy: 50, w: 20, h: 10, angle: deg(10), winding: 1 };
  const before = corners(rect);
  // Drag corner 2 far past corner 0.
  const out = resizeRect(rect, 1, 1, [0, 0]);
  near(out.w, MIN_SIZE);
  near(out.h, MIN_SIZE);
  const after = corners(out);
  nearPoint(after[0], before[0], 1e-9);
  assert.ok(signedArea(after) > 0, 'still clockwise');
  // Same for a counter-clockwise (winding -1) rectangle: its winding survives.
  const ccw = { ...rect, winding: -1 };
  const outCcw = resizeRect(ccw, -1, 0, [500, 500]);
  near(outCcw.w, MIN_SIZE);
  assert.ok(signedArea(corners(outCcw)) < 0, 'still counter-clockwise');
  nearPoint(corners(outCcw)[1], corners(ccw)[1], 1e-9);
});

test('rotation follows the swept angle and Shift snaps to 15°', () => {
  const rect = { cx: 0, cy: 0, angle: deg(10) };
  near(rotationAngle(rect, [0, -10], [10, 0]), deg(100));
  near(rotationAngle(rect, [0, -10], [10, 0], true), deg(105));
  near(rotationAngle({ ...rect, angle: 0 }, [10, 0], [10, 1], true), 0); // 5.7° rounds down
  near(snapAngle(deg(7.4)), 0);
  near(snapAngle(deg(7.6)), deg(15));
  near(snapAngle(deg(-52)), deg(-45));
  near(snapAngle(deg(178)), Math.PI);
  for (let a = -400; a <= 400; a += 3.7) {
    const s = snapAngle(deg(a));
    const steps = s / deg(15);
    near(steps, Math.round(steps), 1e-9, `snap ${a}°`);
    assert.ok(s > -Math.PI - EPS && s <= Math.PI + EPS);
  }
});

test('normalizeAngle maps into (-π, π]', () => {
  near(normalizeAngle(3 * Math.PI), Math.PI);
  near(normalizeAngle(-Math.PI), Math.PI);
  near(normalizeAngle(deg(370)), deg(10));
  near(normalizeAngle(deg(-190)), deg(170));
});

test('grasp axis is perpendicular to the longest edge, θ in [0, π)', () => {
  near(graspAxis({ w: 60, h: 30, angle: 0 }).theta, Math.PI / 2);
  near(graspAxis({ w: 60, h: 30, angle: 0 }).half, 15);
  near(graspAxis({ w: 20, h: 50, angle: 0 }).theta, 0);
  near(graspAxis({ w: 60, h: 30, angle: deg(30) }).theta, deg(120));
  near(graspAxis({ w: 60, h: 30, angle: deg(120) }).theta, deg(30));
  near(graspAxis({ w: 60, h: 30, angle: deg(-30) }).theta, deg(60));
});

test('viewport: screen ↔ image, zoom keeps the point under the cursor, fit centres the image', () => {
  const vp = { scale: 2, tx: 10, ty: -5 };
  nearPoint(toImage(vp, ...toScreen(vp, 12.5, 7)), [12.5, 7]);
  const z = zoomAt(vp, 100, 80, 1.7);
  near(z.scale, 3.4);
  nearPoint(toImage(z, 100, 80), toImage(vp, 100, 80));
  const f = fitViewport(640, 480, 520, 320, 4);
  near(f.scale, (320 - 8) / 480);
  // The image spans [-0.5, W - 0.5]: its middle lands in the middle of the view.
  nearPoint(toScreen(f, 319.5, 239.5), [260, 160]);
  const zoomedOut = zoomAt(vp, 0, 0, 1e-9);
  assert.ok(zoomedOut.scale > 0);
});

test('hit tests work in screen pixels, so handles keep their size at any zoom', () => {
  const rect = { cx: 100, cy: 100, w: 60, h: 30, angle: deg(25), winding: 1 };
  for (const scale of [1, 4, 12]) {
    const vp = { scale, tx: 7, ty: 3 };
    const [c2x, c2y] = toScreen(vp, ...corners(rect)[2]);
    assert.deepEqual(hitTest(rect, vp, c2x + HANDLE_HIT - 1, c2y, true), {
      type: 'scale',
      hx: 1,
      hy: 1,
      name: 'br',
    });
    // A few screen px beyond the handle's reach, outward along the height axis (off the box): nothing.
    const uy = [-Math.sin(rect.angle), Math.cos(rect.angle)];
    const out = [c2x + uy[0] * (HANDLE_HIT + 3), c2y + uy[1] * (HANDLE_HIT + 3)];
    assert.equal(hitTest(rect, vp, ...out, true), null, `scale ${scale}`);
    // The centre moves; without handles (not selected) a point near a corner inside the box is body.
    assert.deepEqual(hitTest(rect, vp, ...toScreen(vp, 100, 100), true), { type: 'move' });
    const inside = toScreen(vp, ...corners({ ...rect, w: rect.w - 2, h: rect.h - 2 })[2]);
    assert.deepEqual(hitTest(rect, vp, ...inside, false), { type: 'move' });
    // The rotation knob sits ROTATE_OFFSET screen px above the middle of the v0→v1 edge.
    const { rotate } = handlePositions(rect, vp);
    const [p0, p1] = corners(rect);
    const top = toScreen(vp, (p0[0] + p1[0]) / 2, (p0[1] + p1[1]) / 2);
    near(Math.hypot(rotate.x - top[0], rotate.y - top[1]), ROTATE_OFFSET);
    assert.deepEqual(hitTest(rect, vp, rotate.x, rotate.y, true), { type: 'rotate' });
  }
});

test('edge handles hide when the edge is too short on screen, corners stay', () => {
  const rect = { cx: 10, cy: 10, w: 6, h: 4, angle: 0 };
  const names = (scale) => handlePositions(rect, { scale, tx: 0, ty: 0 }).handles.map((h) => h.name);
  assert.deepEqual(names(1), ['tl', 'tr', 'br', 'bl']);
  assert.deepEqual(names(20), ['tl', 'tr', 'br', 'bl', 't', 'r', 'b', 'l']);
});

test('History: undo/redo walk the snapshot stack, a new push drops the redo branch', () => {
  const h = new History(3);
  h.reset('a');
  assert.equal(h.canUndo, false);
  h.push('b');
  h.push('c');
  assert.equal(h.undo(), 'b');
  assert.equal(h.undo(), 'a');
  assert.equal(h.undo(), null);
  assert.equal(h.redo(), 'b');
  h.push('d');
  assert.equal(h.canRedo, false);
  h.push('e'); // beyond the limit of 3: 'a' is dropped
  assert.deepEqual(h.states, ['b', 'd', 'e']);
});

test('GraspCanvas drag: live events while moving, exactly one object:modified at the end', () => {
  const c = new GraspCanvas({ width: 640, height: 480 });
  c.setViewport({ scale: 2, tx: 0, ty: 0 });
  const events = [];
  for (const name of ['object:moving', 'object:scaling', 'object:rotating', 'object:modified', 'selection:created', 'selection:cleared', 'object:added']) {
    c.on(name, (e) => events.push([name, e.action]));
  }
  const r = c.add(new GraspRect({ cx: 100, cy: 100, w: 60, h: 30 }));
  assert.deepEqual(events.splice(0), [['object:added', undefined], ['selection:created', undefined]]);

  // Move: press in the body (screen = image · 2), drag 20 screen px = 10 image px.
  c.pointerDown(200, 200);
  for (let i = 1; i <= 5; i++) c.pointerMove(200 + 4 * i, 200);
  c.pointerUp();
  near(r.cx, 110);
  assert.deepEqual(events.splice(0).map((e) => e[0]), [...Array(5).fill('object:moving'), 'object:modified']);

  // A click without travel selects but modifies nothing.
  c.pointerDown(220, 200);
  c.pointerMove(220.5, 200);
  c.pointerUp();
  assert.deepEqual(events.splice(0), []);

  // Resize from corner 2 (screen (280, 230)); corner 0 stays.
  const c0 = r.corners()[0];
  c.pointerDown(280, 230);
  c.pointerMove(300, 260);
  c.pointerMove(320, 270);
  c.pointerUp();
  nearPoint(r.corners()[0], c0);
  near(r.w, 80);
  near(r.h, 50);
  assert.deepEqual(events.splice(0).map((e) => e[0]), ['object:scaling', 'object:scaling', 'object:modified']);

  // Rotate with Shift: snapped to a multiple of 15°.
  const { rotate } = handlePositions(r, c.viewport);
  c.pointerDown(rotate.x, rotate.y);
  const [cx, cy] = toScreen(c.viewport, r.cx, r.cy);
  c.pointerMove(cx + 100, cy - 60, { shift: true });
  c.pointerUp();
  const steps = r.angle / deg(15);
  near(steps, Math.round(steps), 1e-9);
  assert.notEqual(r.angle, 0);
  assert.deepEqual(events.splice(0).map((e) => e[0]), ['object:rotating', 'object:modified']);

  // Empty space with the middle button, or Space held: clears nothing, pans the shared viewport.
  c.pointerDown(5, 5, { button: 1 });
  c.pointerMove(25, 15);
  c.pointerUp();
  assert.deepEqual(c.viewport, { scale: 2, tx: 20, ty: 10 });
  c.spaceHeld = true;
  c.pointerDown(5, 5);
  c.pointerMove(15, 5);
  c.pointerUp();
  c.spaceHeld = false;
  assert.deepEqual(c.viewport, { scale: 2, tx: 30, ty: 10 });
  assert.equal(c.objects.length, 1);
  assert.deepEqual(events.splice(0), []);

  // A left click on empty image clears the selection and draws nothing.
  c.pointerDown(5, 5);
  c.pointerMove(7, 6);
  c.pointerUp();
  assert.equal(c.selected, null);
  assert.equal(c.objects.length, 1);
  assert.deepEqual(events.splice(0), [['selection:cleared', undefined]]);
});

test('modify emits object:modified only when something changed', () => {
  const c = new GraspCanvas();
  const r = c.add(new GraspRect({ cx: 1, cy: 2, w: 3, h: 4 }));
  let n = 0;
  c.on('object:modified', () => n++);
  assert.equal(c.modify(r, { cx: 1 }), false);
  assert.equal(c.modify(r, { cx: 5 }), true);
  assert.equal(n, 1);
  assert.equal(c.selectedIndex, 0);
  c.remove(r);
  assert.equal(c.selectedIndex, -1);
});
