// Model proposals in static/editor.js: proposal → label rectangle, the overlay's segments, picking one by a
// click. Run with `node --test static/tests/`.
import test from 'node:test';
import assert from 'node:assert/strict';

import {
  GraspCanvas,
  GraspRect,
  PROPOSAL_HIT,
  corners,
  graspAxis,
  hitProposal,
  proposalRect,
  proposalSegments,
  rectFromPoints,
  scoreColor,
  toScreen,
} from '../editor.js';

const deg = (d) => (d * Math.PI) / 180;

function near(actual, expected, eps = 1e-6, msg = '') {
  assert.ok(Math.abs(actual - expected) <= eps, `${msg} expected ${expected}, got ${actual}`);
}

/** Difference of two grasp angles modulo π (a parallel-jaw grasp is symmetric), in [0, π/2]. */
function angleDiff(a, b) {
  const d = (((a - b) % Math.PI) + Math.PI) % Math.PI;
  return Math.min(d, Math.PI - d);
}

/** The server's `RotatedRect::grasp_orientation` (src/geometry.rs) on four corners: ⊥ the longest edge, [0, π). */
function serverGraspOrientation(points) {
  const edge = (i) => [points[(i + 1) % 4][0] - points[i][0], points[(i + 1) % 4][1] - points[i][1]];
  const [e0, e1] = [edge(0), edge(1)];
  const [ex, ey] = Math.hypot(...e0) >= Math.hypot(...e1) ? e0 : e1;
  const a = Math.atan2(ey, ex) + Math.PI / 2;
  return ((a % Math.PI) + Math.PI) % Math.PI;
}

const dot = (a, b) => a[0] * b[0] + a[1] * b[1];
const sub = (a, b) => [a[0] - b[0], a[1] - b[1]];

const THETAS = [0, deg(1e-7), deg(30), deg(45), deg(90), deg(120), deg(179.9), Math.PI - 1e-12, 1.5707963705062866];

test('a proposal becomes a rectangle whose grasp orientation is its theta (editor and server rules)', () => {
  for (const theta of THETAS) {
    const g = { x: 341.9, y: 221.4, theta, score: 0.85, width_px: 12.96 };
    const rect = proposalRect(g);
    near(rect.cx, g.x);
    near(rect.cy, g.y);
    const axis = graspAxis(rect);
    near(angleDiff(axis.theta, theta), 0, 1e-9, `θ ${theta}: editor`);
    assert.ok(axis.theta >= 0 && axis.theta < Math.PI, `in [0, π): ${axis.theta}`);
    near(angleDiff(serverGraspOrientation(corners(rect)), theta), 0, 1e-9, `θ ${theta}: server`);
  }
});

test('proposal rectangle corners: 2·width_px along the jaw axis, width_px along the closing axis', () => {
  const g = { x: 100, y: 50, theta: deg(30), score: 0.7, width_px: 10 };
  const pts = corners(proposalRect(g));
  const u = [Math.cos(g.theta), Math.sin(g.theta)];
  const v = [-u[1], u[0]];
  for (const p of pts) {
    const d = sub(p, [g.x, g.y]);
    near(Math.abs(dot(d, u)), 5, 1e-9, 'half extent along u');
    near(Math.abs(dot(d, v)), 10, 1e-9, 'half extent along v');
  }
  // v0→v1 lies along a plate (the jaw axis), as in the Cornell format; the order is clockwise on screen.
  const e0 = sub(pts[1], pts[0]);
  near(Math.abs(dot(e0, u)), 0, 1e-9);
  near(Math.hypot(...e0), 20, 1e-9);
  const e1 = sub(pts[2], pts[1]);
  assert.ok(e0[0] * e1[1] - e0[1] * e1[0] > 0, 'clockwise (y down)');
  // Exact numbers for two easy cases. θ = 0 closes along x; the plates run along y, v0→v1 upwards.
  const flat = corners(proposalRect({ x: 10, y: 20, theta: 0, width_px: 4 }));
  const expected = [
    [8, 24],
    [8, 16],
    [12, 16],
    [12, 24],
  ];
  flat.forEach((p, i) => {
    near(p[0], expected[i][0], 1e-9, `corner ${i} x`);
    near(p[1], expected[i][1], 1e-9, `corner ${i} y`);
  });
  // θ = 90° closes along y: an axis-aligned rectangle at angle 0, 2·width_px wide (x) and width_px high (y).
  const upright = proposalRect({ x: 10, y: 20, theta: Math.PI / 2, width_px: 4 });
  near(upright.angle, 0, 1e-12);
  assert.deepEqual([upright.w, upright.h], [8, 4]);
});

test('orientation survives the label round trip (corners → API label → rectangle)', () => {
  for (const theta of THETAS) {
    const g = { x: 200.25, y: 133.5, theta, width_px: 13.2 };
    const label = new GraspRect({ ...proposalRect(g), kind: 'positive' }).toLabel();
    assert.equal(label.class, 'positive');
    // The server stores the corners; a reload fits a rectangle to them again.
    const back = GraspRect.fromLabel(JSON.parse(JSON.stringify(label)));
    near(angleDiff(graspAxis(back).theta, theta), 0, 1e-9, `θ ${theta}`);
    near(back.cx, g.x, 1e-9);
    near(back.cy, g.y, 1e-9);
    const fitted = rectFromPoints(label.points);
    near(Math.max(fitted.w, fitted.h), 2 * g.width_px, 1e-9);
    near(Math.min(fitted.w, fitted.h), g.width_px, 1e-9);
    near(graspAxis(back).half, g.width_px / 2, 1e-9, 'the label draws the plate centre distance');
  }
});

test('a degenerate width still gives a valid rectangle', () => {
  for (const width_px of [0, -3, Number.NaN, undefined]) {
    const r = proposalRect({ x: 1, y: 2, theta: 0.4, width_px });
    assert.ok(r.w > r.h && r.h > 0, JSON.stringify(r));
    near(angleDiff(graspAxis(r).theta, 0.4), 0, 1e-9);
  }
});

test('overlay segments: the closing axis at full opening (2·width_px) and a plate bar at each end', () => {
  const g = { x: 50, y: 40, theta: deg(90), width_px: 8 };
  const { axis, bars } = proposalSegments(g);
  // θ = 90°: the closing axis runs down the screen (y grows), the plates lie along x.
  near(axis[0][0], 50);
  near(axis[0][1], 32);
  near(axis[1][0], 50);
  near(axis[1][1], 48);
  near(Math.hypot(...sub(axis[1], axis[0])), 16);
  assert.equal(bars.length, 2);
  for (const [k, bar] of bars.entries()) {
    const mid = [(bar[0][0] + bar[1][0]) / 2, (bar[0][1] + bar[1][1]) / 2];
    near(mid[0], axis[k][0], 1e-9);
    near(mid[1], axis[k][1], 1e-9);
    near(Math.abs(bar[1][0] - bar[0][0]), 8, 1e-9, 'plate length');
    near(bar[1][1] - bar[0][1], 0, 1e-9, 'plates ⊥ the closing axis');
  }
});

test('hitProposal picks the nearest line within the tolerance, in screen px', () => {
  const vp = { scale: 2, tx: 10, ty: -5 };
  const proposals = [
    { x: 100, y: 100, theta: 0, width_px: 10 }, // screen x 190…230 at y 195
    { x: 100, y: 104, theta: 0, width_px: 10 }, // screen y 203
    { x: 300, y: 100, theta: deg(90), width_px: 10 },
  ];
  const [sx, sy] = toScreen(vp, 95, 100);
  assert.equal(hitProposal(proposals, vp, sx, sy), 0);
  assert.equal(hitProposal(proposals, vp, sx, sy + 5), 1, 'nearer the second line');
  assert.equal(hitProposal(proposals, vp, sx, sy + 4), 0, 'a tie keeps the first (best) proposal');
  assert.equal(hitProposal(proposals, vp, sx, sy - PROPOSAL_HIT - 0.1), -1);
  // Past the end of the line (beyond the plates) there is nothing to pick.
  const [ex, ey] = toScreen(vp, 110 + PROPOSAL_HIT, 100);
  assert.equal(hitProposal(proposals, vp, ex, ey), -1);
  const [vx, vy] = toScreen(vp, 300, 92);
  assert.equal(hitProposal(proposals, vp, vx + 3, vy), 2);
  assert.equal(hitProposal([], vp, sx, sy), -1);
});

test('scoreColor runs from magenta to cyan and clamps', () => {
  assert.equal(scoreColor(0), 'hsl(300, 100%, 64%)');
  assert.equal(scoreColor(1), 'hsl(180, 100%, 64%)');
  assert.equal(scoreColor(7), scoreColor(1));
  assert.equal(scoreColor(Number.NaN), scoreColor(0));
});

test('GraspCanvas: a click on a proposal picks it; a drag from it draws; the selection keeps its handles', () => {
  const c = new GraspCanvas({ width: 400, height: 300 });
  const picked = [];
  const changed = [];
  c.on('proposal:picked', (e) => picked.push(e));
  c.on('proposals:changed', (e) => changed.push(e.proposals.length));
  const g = { x: 100, y: 100, theta: 0, score: 0.9, width_px: 10 };
  c.setProposals([g]);
  assert.deepEqual(changed, [1]);
  assert.equal(c.cursorAt(100, 100), 'copy');

  c.pointerDown(104, 100);
  c.pointerUp();
  assert.equal(picked.length, 1);
  assert.equal(picked[0].index, 0);
  assert.equal(picked[0].proposal, g);
  assert.equal(c.objects.length, 0, 'picking adds nothing by itself');

  // A drag from a proposal is no click: it draws a label, as on empty image; it leaves the viewport alone.
  c.pointerDown(104, 100);
  c.pointerMove(130, 120);
  c.pointerUp();
  assert.equal(picked.length, 1, 'a drag is no click');
  assert.deepEqual(c.viewport, { scale: 1, tx: 0, ty: 0 });
  assert.equal(c.objects.length, 1, 'the drag drew a label');
  c.remove(c.objects[0]);

  // A label body under the line loses to the proposal, unless it is the selected label.
  const rect = new GraspRect({ cx: 100, cy: 100, w: 30, h: 20 });
  c.add(rect, { select: false });
  c.pointerDown(104, 100);
  c.pointerUp();
  assert.equal(picked.length, 2);
  assert.equal(c.selected, null);
  c.setActive(rect);
  c.pointerDown(104, 100);
  c.pointerUp();
  assert.equal(picked.length, 2, 'the selection wins');
  assert.equal(c.selected, rect);

  c.setProposals([]);
  assert.deepEqual(changed, [1, 0]);
  assert.equal(c.cursorAt(104, 100), 'move');
});
