/** The commands behind the toolbar's `data-action` buttons and the keyboard shortcuts. */
import { GraspRect, toImage } from './editor.js';
import { api } from './annotator-api.js';
import { $, say } from './annotator-dom.js';
import { acceptProposals, predict, showProposals } from './annotator-proposals.js';
import { fitViews, info, refresh, restore, saver, showLabels, tree } from './annotator-scene.js';
import { canvas, page, undoStack, views } from './annotator-state.js';
import { STATUS_TEXT } from './annotator-tree.js';

/** Size of a label made by the add buttons, image px. */
const NEW_LABEL = { w: 60, h: 30 };

/** Adds a default-sized label of `kind` in the middle of the current view, kept inside the image. */
function addLabel(kind) {
  if (!page.scene) return;
  const view = page.lastView ?? views.depth;
  const [x, y] = toImage(canvas.viewport, view.width / 2, view.height / 2);
  const clamp = (v, half, size) => (size - 1 < 2 * half ? (size - 1) / 2 : Math.min(Math.max(v, half), size - 1 - half));
  const rect = new GraspRect({
    cx: clamp(x, NEW_LABEL.w / 2, page.scene.width),
    cy: clamp(y, NEW_LABEL.h / 2, page.scene.height),
    w: NEW_LABEL.w,
    h: NEW_LABEL.h,
    kind,
  });
  canvas.add(rect); // emits object:added → commit
}

function nudge(dx, dy) {
  const rect = canvas.selected;
  if (rect) canvas.modify(rect, { cx: rect.cx + dx, cy: rect.cy + dy }, 'nudge');
}

async function markStatus(status) {
  if (!page.scene) return;
  if ((saver.dirty || saver.inFlight) && !(await saver.save())) {
    say('Save the labels first (see above), then mark the scene.', 'warn');
    return;
  }
  try {
    const fresh = await api('PUT', `/api/scenes/${page.scene.id}/status`, { status });
    if (page.scene?.id !== fresh.id) return;
    page.scene = { ...page.scene, ...fresh };
    tree.update(fresh);
    refresh();
    say(`“${fresh.name}” marked ${STATUS_TEXT[fresh.status] ?? fresh.status}.`, 'ok');
  } catch (err) {
    say(`Cannot change the status: ${err.message}`, 'error');
  }
}

async function reloadTheirs() {
  if (!page.scene) return;
  const version = saver.conflict?.version;
  const ok = window.confirm(
    `Discard your unsaved changes to “${page.scene.name}” and load the labels saved elsewhere` +
      `${version == null ? '' : ` (version ${version})`}?`,
  );
  if (!ok) return;
  const id = page.scene.id;
  try {
    const data = await api('GET', `/api/scenes/${id}/labels`);
    if (page.scene?.id !== id) return;
    showLabels(data);
    say(`Loaded their labels: version ${data.version}.`, 'ok');
  } catch (err) {
    say(`Cannot reload the labels: ${err.message}`, 'error');
  }
}

async function save() {
  if (!page.scene) return;
  if (saver.conflict) {
    say('There is a conflict: choose “Reload theirs” or “Keep mine” first.', 'warn');
    return;
  }
  if (!saver.dirty && !saver.inFlight) {
    say('Nothing to save.');
    return;
  }
  await saver.save();
}

export function toggleHelp(show = $('#shortcuts').hidden) {
  $('#shortcuts').hidden = !show;
}

/** Everything a `data-action` button or a shortcut can do. */
const commands = {
  'add-positive': () => addLabel('positive'),
  'add-negative': () => addLabel('negative'),
  save,
  remove: () => canvas.selected && canvas.remove(canvas.selected), // emits object:removed → commit
  undo: () => {
    const state = undoStack.undo();
    if (state) restore(state);
  },
  redo: () => {
    const state = undoStack.redo();
    if (state) restore(state);
  },
  'mark-done': () => markStatus('done'),
  'mark-in-progress': () => markStatus('in_progress'),
  'conflict-reload': reloadTheirs,
  'conflict-keep': async () => {
    try {
      await saver.keepMine();
    } catch (err) {
      say(`Cannot save: ${err.message}`, 'error');
    }
  },
  fit: fitViews,
  predict,
  'accept-proposals': () => acceptProposals(canvas.proposals.map((_, i) => i)),
  'clear-proposals': () => {
    showProposals([]);
    say('Proposals cleared.');
  },
  help: () => toggleHelp(),
  'close-help': () => toggleHelp(false),
};

export function run(action) {
  const result = commands[action]?.();
  refresh();
  return result;
}

/** True when keys belong to the focused element (typing a number, picking an option). */
function isTyping(target) {
  if (!(target instanceof HTMLElement)) return false;
  if (target.isContentEditable || target.tagName === 'TEXTAREA' || target.tagName === 'SELECT') return true;
  return target.tagName === 'INPUT' && !['range', 'button', 'checkbox', 'radio', 'submit', 'reset'].includes(target.type);
}

export function onKeyDown(e) {
  const mod = e.ctrlKey || e.metaKey;
  const key = e.key.length === 1 ? e.key.toLowerCase() : e.key;
  if (mod && key === 's') {
    e.preventDefault(); // the browser's "save page" would be no help here
    if (isTyping(e.target)) info.apply(e.target); // save what was just typed too
    run('save');
    return;
  }
  if (key === 'Escape') {
    if (!$('#shortcuts').hidden) toggleHelp(false);
    else if (isTyping(e.target)) e.target.blur();
    else canvas.setActive(null);
    return;
  }
  if (isTyping(e.target)) return;
  if (mod && key === 'z') {
    e.preventDefault();
    run(e.shiftKey ? 'redo' : 'undo');
    return;
  }
  if (mod && key === 'y') {
    e.preventDefault();
    run('redo');
    return;
  }
  if (mod || e.altKey) return;
  const arrows = { ArrowLeft: [-1, 0], ArrowRight: [1, 0], ArrowUp: [0, -1], ArrowDown: [0, 1] };
  if (key in arrows) {
    if (!canvas.selected || e.target.type === 'range') return; // a focused slider keeps its arrows
    e.preventDefault();
    const step = e.shiftKey ? 10 : 1;
    nudge(arrows[key][0] * step, arrows[key][1] * step);
    return;
  }
  const keys = {
    1: 'add-positive',
    2: 'add-negative',
    Delete: 'remove',
    Backspace: 'remove',
    '?': 'help',
    0: 'fit',
    f: 'fit',
    p: 'predict',
  };
  if (key in keys) {
    e.preventDefault();
    run(keys[key]);
  }
}
