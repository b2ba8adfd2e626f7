// The annotator page's pure rules (static/annotator-logic.js): run with `node --test static/tests/`.
import test from 'node:test';
import assert from 'node:assert/strict';

import {
  GT_COLOR,
  folderProgress,
  neighbourScene,
  nextOpenScene,
  recolorGraspable,
  saveErrorText,
  sceneOrder,
  scoreText,
} from '../annotator-logic.js';

test('a refused save is one sentence in the page numbering, without the server\'s 0-based prefix', () => {
  const text = saveErrorText(26, 'label 26: corner 0 (676.8, -85.3) is outside the 640×480 image');
  assert.equal(
    text,
    'Not saved: label #27 (now selected) is refused because corner 0 (676.8, -85.3) is outside the 640×480 image.',
  );
  assert.ok(!/label 26/.test(text));
  assert.ok(text.endsWith('.') && !/[.;:]\s+[A-Z]/.test(text.slice(11)), 'one sentence');
  assert.match(saveErrorText(0, ''), /^Not saved: label #1 .*not a valid label\.$/);
});

test('scene order follows the tree; next/previous stop at the ends; Done-and-next skips done scenes', () => {
  const folders = [
    { name: 'a', scenes: [{ id: 4 }, { id: 2 }] },
    { name: 'b', scenes: [{ id: 9 }, { id: 7 }] },
  ];
  const order = sceneOrder(folders);
  assert.deepEqual(order, [4, 2, 9, 7]);
  assert.equal(neighbourScene(order, 2, 1), 9);
  assert.equal(neighbourScene(order, 2, -1), 4);
  assert.equal(neighbourScene(order, 7, 1), null);
  assert.equal(neighbourScene(order, 4, -1), null);
  assert.equal(neighbourScene(order, 99, 1), 4);
  assert.equal(neighbourScene([], 1, 1), null);
  const scenes = new Map([[4, {}], [2, {}], [9, { status: 'done' }], [7, { status: 'in_progress' }]]);
  assert.equal(nextOpenScene(order, scenes, 2), 7);
  assert.equal(nextOpenScene(order, scenes, 7), null);
});

test('folder progress counts done scenes', () => {
  const p = folderProgress([{ status: 'done' }, { status: 'in_progress' }, { status: 'done' }, {}]);
  assert.deepEqual(p, { done: 2, total: 4, text: '2/4 done' });
  assert.equal(folderProgress([]).text, '0/0 done');
});

test('the overlay recolour repaints exactly the pure-green pixels', () => {
  const data = new Uint8ClampedArray([0, 255, 0, 255, 0, 254, 0, 255, 10, 255, 0, 255, 0, 255, 0, 128]);
  assert.equal(recolorGraspable(data), 2);
  assert.deepEqual([...data], [...GT_COLOR, 255, 0, 254, 0, 255, 10, 255, 0, 255, ...GT_COLOR, 128]);
});

test('scores read with two decimals', () => {
  assert.equal(scoreText(0.8949), '0.89');
  assert.equal(scoreText(Number.NaN), '–');
});
