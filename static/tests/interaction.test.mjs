// The press policy, drawing by drag, keeping labels in the image, fit, the θ field and proposal coverage of
// static/editor.js (issue #15): run with `node --test static/tests/`.
import test from 'node:test';
import assert from 'node:assert/strict';

import {
  DEFAULT_GRASP,
  GraspCanvas,
  GraspRect,
  MIN_SIZE,
  SMALL_HANDLE_SIZE,
  angleForGraspTheta,
  contentBounds,
  corners,
  drawnGrasp,
  fitBox,
  graspAxis,
  handlePositions,
  hitTest,
  insideImage,
  toImage,
  toScreen,
  uncoveredProposals,
} from '../editor.js';

const deg = (d) => (d * Math.PI) / 180;
const near = (a, b, eps = 1e-6, msg = '') => assert.ok(Math.abs(a - b) <= eps, `${msg} expected ${b}, got ${a}`);
/** Difference of two axis angles modulo π. */
const axisDiff = (a, b) => {
  const d = Math.abs(a - b) % Math.PI;
  return Math.min(d, Math.PI - d);
};

/** Every screen point on a 1 px grid over the rectangle's screen bounds that lies strictly inside it. */
function insidePoints(rect, vp) {
  const pts = corners(rect).map(([x, y]) => toScreen(vp, x, y));
  const xs = pts.map((p) => p[0]);
  const ys = pts.map((p) => p[1]);
  const out = [];
  for (let sx = Math.floor(Math.min(...xs)); sx <= Math.max(...xs); sx++) {
    for (let sy = Math.floor(Math.min(...ys)); sy <= Math.max(...ys); sy++) {
      const [x, y] = toImage(vp, sx, sy);
      const c = Math.cos(rect.angle);
      const s = Math.sin(rect.angle);
      const lx = (x - rect.cx) * c + (y - rect.cy) * s;
      const ly = -(x - rect.cx) * s + (y - rect.cy) * c;
      if (Math.abs(lx) < rect.w / 2 && Math.abs(ly) < rect.h / 2) out.push([sx, sy, lx, ly]);
    }
  }
  return out;
}

test('a centre press on a selected 16×4 label moves it at 65 % and 190 %, and a centre drag keeps its size', () => {
  for (const scale of [0.65, 1.9]) {
    const c = new GraspCanvas({ width: 640, height: 480 });
    c.setViewport({ scale, tx: 3.3, ty: 7.1 });
    const r = c.add(new GraspRect({ cx: 300, cy: 200, w: 16, h: 4, angle: deg(10) }));
    const [sx, sy] = toScreen(c.viewport, 300, 200);
    // Up to half a pixel off centre, as a real pointer at whole pixels is.
    for (const [dx, dy] of [[0, 0], [0.5, 0.5], [-0.5, 0.5]]) {
      assert.deepEqual(hitTest(r, c.viewport, sx + dx, sy + dy, true), { type: 'move' }, `scale ${scale}`);
    }
    c.pointerDown(Math.round(sx), Math.round(sy));
    for (let k = 1; k <= 8; k++) c.pointerMove(Math.round(sx) + 5 * k, Math.round(sy) + 3 * k);
    c.pointerUp();
    near(r.w, 16, 1e-9);
    near(r.h, 4, 1e-9);
    near(r.cx, 300 + 40 / scale, 1e-9);
    near(r.cy, 200 + 24 / scale, 1e-9);
  }
});

test('inside the outline, past the thin band at it, every press moves — big and small labels, any zoom', () => {
  for (const [w, h] of [[60, 30], [16, 4]]) {
    for (const scale of [0.65, 1, 1.9, 4]) {
      const vp = { scale, tx: 0.4, ty: 0.2 };
      const rect = { cx: 100, cy: 80, w, h, angle: deg(25), winding: 1 };
      const band = Math.min(2, (Math.min(w, h) * scale) / 6);
      for (const [sx, sy, lx, ly] of insidePoints(rect, vp)) {
        const depth = Math.min(w / 2 - Math.abs(lx), h / 2 - Math.abs(ly)) * scale;
        if (depth > band) {
          assert.deepEqual(hitTest(rect, vp, sx, sy, true), { type: 'move' }, `${w}×${h} at ${scale}: (${sx}, ${sy})`);
        }
      }
    }
  }
});

test('small labels get four smaller corner handles outside their corners; big ones keep all eight', () => {
  const small = { cx: 100, cy: 80, w: 16, h: 4, angle: 0, winding: 1 };
  const vp = { scale: 0.65, tx: 0, ty: 0 };
  const { handles, size } = handlePositions(small, vp);
  assert.equal(size, SMALL_HANDLE_SIZE);
  assert.deepEqual(handles.map((h) => h.name), ['tl', 'tr', 'br', 'bl']);
  const br = handles.find((h) => h.name === 'br');
  const [c2x, c2y] = toScreen(vp, ...corners(small)[2]);
  // Just outside corner 2, beyond it in x and y: the press there resizes from corner 2.
  near(br.x, c2x + SMALL_HANDLE_SIZE / 2);
  near(br.y, c2y + SMALL_HANDLE_SIZE / 2);
  assert.deepEqual(hitTest(small, vp, br.x, br.y, true), { type: 'scale', hx: 1, hy: 1, name: 'br' });
  const big = { cx: 100, cy: 80, w: 60, h: 30, angle: 0, winding: 1 };
  assert.equal(handlePositions(big, { scale: 2, tx: 0, ty: 0 }).handles.length, 8);
});

test('Alt+press on a handle moves the label instead of resizing it', () => {
  const c = new GraspCanvas({ width: 640, height: 480 });
  c.setViewport({ scale: 2, tx: 0, ty: 0 });
  const r = c.add(new GraspRect({ cx: 100, cy: 100, w: 60, h: 30 }));
  const [c2x, c2y] = toScreen(c.viewport, ...r.corners()[2]);
  c.pointerDown(c2x - 1, c2y - 1, { alt: true });
  c.pointerMove(c2x + 19, c2y - 1);
  c.pointerUp();
  near(r.w, 60);
  near(r.cx, 110);
  // A small label's handles lie outside it; Alt+press there moves the label too.
  const small = c.add(new GraspRect({ cx: 300, cy: 300, w: 16, h: 4 }));
  const br = handlePositions(small, c.viewport).handles.find((h) => h.name === 'br');
  c.pointerDown(br.x, br.y, { alt: true });
  c.pointerMove(br.x + 10, br.y);
  c.pointerUp();
  assert.deepEqual([small.cx, small.w, small.h], [305, 16, 4]);
});

test('drawnGrasp: the drag is the closing axis, the plates take the default width', () => {
  const g = drawnGrasp([100, 100], [100 + 10 * Math.cos(deg(30)), 100 + 10 * Math.sin(deg(30))]);
  near(g.h, 10);
  near(g.w, DEFAULT_GRASP.w);
  near(graspAxis(g).theta, deg(30));
  near(graspAxis(g).half, 5);
  near(g.cx, 100 + 5 * Math.cos(deg(30)));
  // A drag longer than the plates: the jaw side grows with it, so the axis still reads back as dragged.
  const long = drawnGrasp([0, 0], [0, 40]);
  near(axisDiff(graspAxis(long).theta, deg(90)), 0);
  near(long.h, 40);
  assert.ok(long.w >= long.h);
  near(drawnGrasp([5, 5], [5, 5]).h, MIN_SIZE);
});

test('a left drag on empty image draws one positive label (one object:added), a short one draws nothing', () => {
  const c = new GraspCanvas({ width: 640, height: 480 });
  c.setViewport({ scale: 2, tx: 0, ty: 0 });
  const added = [];
  c.on('object:added', (e) => added.push(e.target));
  const drawing = [];
  c.on('object:drawing', (e) => drawing.push(e.preview));
  c.pointerDown(200, 200);
  for (let k = 1; k <= 5; k++) c.pointerMove(200 + 6 * k, 200 + 8 * k); // 30 × 40 screen px = 15 × 20 image px
  assert.equal(c.objects.length, 0, 'nothing is added before the release');
  assert.ok(drawing.length >= 4);
  c.pointerUp();
  assert.equal(added.length, 1);
  const r = c.objects[0];
  assert.equal(c.selected, r);
  assert.equal(r.kind, 'positive');
  near(r.h, 25);
  near(r.w, 25, 1e-9, 'a 25 px opening is longer than the 24 px default plates');
  near(graspAxis(r).theta, Math.atan2(20, 15));
  c.pointerDown(400, 400);
  c.pointerMove(404, 402);
  c.pointerUp();
  assert.equal(c.objects.length, 1, 'a 4 px drag is a click');
});

test('a label dragged off the image stops at its border; resizes and rotations stop there too', () => {
  const c = new GraspCanvas({ width: 640, height: 480 });
  c.setViewport({ scale: 1, tx: 0, ty: 0 });
  const r = c.add(new GraspRect({ cx: 600, cy: 40, w: 16, h: 4, angle: deg(30) }));
  c.pointerDown(600, 40);
  for (let k = 1; k <= 8; k++) c.pointerMove(600 + 20 * k, 40 - 30 * k);
  c.pointerUp();
  // Strictly inside (no rounding may put a corner a hair outside), at the border within a micro-pixel.
  assert.ok(insideImage(r, 640, 480, 0), JSON.stringify(r.corners()));
  for (const [x, y] of r.corners()) assert.ok(x <= 639.5 && y >= -0.5, JSON.stringify(r.corners()));
  near(Math.max(...r.corners().map((p) => p[0])), 639.5, 1e-5, 'it slides along the right border');
  near(Math.min(...r.corners().map((p) => p[1])), -0.5, 1e-5, 'and the top');
  near(r.w, 16);

  const big = c.add(new GraspRect({ cx: 100, cy: 100, w: 60, h: 30 }));
  const [c2x, c2y] = toScreen(c.viewport, ...big.corners()[2]);
  c.pointerDown(c2x, c2y);
  c.pointerMove(c2x + 300, c2y + 900);
  c.pointerUp();
  assert.ok(insideImage(big, 640, 480));
  near(Math.max(...big.corners().map((p) => p[1])), 479.5, 1e-4, 'the resize stops at the bottom border');

  const tall = c.add(new GraspRect({ cx: 320, cy: 20, w: 30, h: 20 }));
  const { rotate } = handlePositions(tall, c.viewport);
  c.pointerDown(rotate.x, rotate.y);
  c.pointerMove(320 + 200, 20);
  c.pointerUp();
  assert.ok(insideImage(tall, 640, 480), JSON.stringify(tall.corners()));
  assert.notEqual(tall.angle, 0, 'it turned as far as the border allows');
});

test('fit shows the image and every label, even one left outside by older data', () => {
  const c = new GraspCanvas({ width: 640, height: 480 });
  c.setObjects([new GraspRect({ cx: 660, cy: -40, w: 30, h: 10 })]);
  const box = contentBounds(640, 480, c.objects);
  near(box.x1, 675);
  near(box.y0, -45);
  c.fit(500, 400);
  const vp = c.viewport;
  for (const [x, y] of [...c.objects[0].corners(), [-0.5, -0.5], [639.5, 479.5]]) {
    const [sx, sy] = toScreen(vp, x, y);
    assert.ok(sx >= 0 && sx <= 500 && sy >= 0 && sy <= 400, `(${x}, ${y}) → (${sx}, ${sy})`);
  }
  // Without labels it is the plain image fit.
  const plain = fitBox(contentBounds(640, 480), 500, 400);
  near(plain.scale, Math.min(492 / 640, 392 / 480));
});

test('the θ field sets the grasp orientation modulo π: 200° is 20°, size and centre stay', () => {
  for (const [w, h] of [[24, 12], [12, 24], [10, 10]]) {
    const r = new GraspRect({ cx: 50, cy: 60, w, h, angle: deg(-170) });
    r.set({ angle: angleForGraspTheta(r, deg(200)) });
    near(graspAxis(r).theta, deg(20), 1e-9, `${w}×${h}`);
    r.set({ angle: angleForGraspTheta(r, deg(179.5)) });
    near(graspAxis(r).theta, deg(179.5), 1e-9, `${w}×${h}`);
    assert.deepEqual([r.cx, r.cy, r.w, r.h], [50, 60, w, h]);
  }
});

test('proposals a label already covers (centre inside, axis within 20°) are not proposed again', () => {
  const label = new GraspRect({ cx: 100, cy: 100, w: 24, h: 12 }); // grasp θ 90°
  const ps = [
    { x: 102, y: 101, theta: deg(95), score: 0.9 }, // covered
    { x: 102, y: 101, theta: deg(20), score: 0.8 }, // same place, another grasp
    { x: 140, y: 100, theta: deg(90), score: 0.7 }, // elsewhere
    { x: 99, y: 99, theta: deg(271 - 180), score: 0.6 }, // covered (modulo π)
  ];
  assert.deepEqual(uncoveredProposals(ps, [label]).map((p) => p.score), [0.8, 0.7]);
  assert.equal(uncoveredProposals(ps, []).length, 4);
});

test('addAll is one object:added; cycleSelection walks the labels and wraps', () => {
  const c = new GraspCanvas({ width: 640, height: 480 });
  const events = [];
  c.on('object:added', (e) => events.push(e.targets?.length ?? 1));
  const rs = [1, 2, 3].map((k) => new GraspRect({ cx: 20 * k, cy: 20, w: 10, h: 5 }));
  c.addAll(rs);
  assert.deepEqual(events, [3]);
  assert.equal(c.selected, rs[2]);
  assert.equal(c.cycleSelection(1), rs[0]);
  assert.equal(c.cycleSelection(-1), rs[2]);
  c.setActive(null);
  assert.equal(c.cycleSelection(-1), rs[2]);
});
