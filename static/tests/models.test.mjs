// Which model the annotator uses on a scene (static/annotator-models.js). Run with `node --test static/tests/`.
import test from 'node:test';
import assert from 'node:assert/strict';

import { chooseModel, modelFits, sceneChannels } from '../annotator-models.js';

const IR_DEPTH = { name: 'grasp-ir-depth', channels: ['ir', 'depth'] };
const DEPTH = { name: 'grasp-depth', channels: ['depth'] };
const LIST = [IR_DEPTH, DEPTH];

test('a scene without channels is taken to have all three', () => {
  assert.deepEqual(sceneChannels({}), ['depth', 'ir', 'rgb']);
  assert.deepEqual(sceneChannels(null), ['depth', 'ir', 'rgb']);
  assert.deepEqual(sceneChannels({ channels: ['depth'] }), ['depth']);
});

test('a model fits a scene that has every channel it reads; unsaid channels mean IR + depth', () => {
  assert.ok(modelFits(IR_DEPTH, { channels: ['depth', 'ir'] }));
  assert.ok(!modelFits(IR_DEPTH, { channels: ['depth', 'rgb'] }));
  assert.ok(modelFits(DEPTH, { channels: ['depth'] }));
  assert.ok(!modelFits({ name: 'old' }, { channels: ['depth'] }));
  assert.ok(modelFits({ name: 'old' }, { channels: ['depth', 'ir'] }));
});

test('the wanted model when it fits, else the first loaded model that does', () => {
  const full = { channels: ['depth', 'ir', 'rgb'] };
  const depthOnly = { channels: ['depth'] };
  assert.equal(chooseModel(LIST, 'grasp-depth', full), 'grasp-depth');
  assert.equal(chooseModel(LIST, 'grasp-ir-depth', full), 'grasp-ir-depth');
  assert.equal(chooseModel(LIST, 'grasp-ir-depth', depthOnly), 'grasp-depth');
  assert.equal(chooseModel([IR_DEPTH], 'grasp-ir-depth', depthOnly), null);
});

test('no wish (or an unknown one) takes the first model; no scene takes it as it is', () => {
  assert.equal(chooseModel(LIST, null, null), 'grasp-ir-depth');
  assert.equal(chooseModel(LIST, 'gone', { channels: ['depth', 'ir'] }), 'grasp-ir-depth');
  assert.equal(chooseModel([IR_DEPTH], null, null), 'grasp-ir-depth');
  assert.equal(chooseModel([], 'grasp-depth', null), null);
});
