/**
 * The commands behind the toolbar's `data-action` buttons and the keyboard shortcuts (the `?` dialog in
 * templates/index.html lists them; keep the two in step).
 */
import { DEFAULT_GRASP, GraspRect, clampCenter, toImage } from './editor.js';
import { api } from './annotator-api.js';
import { $, say } from './annotator-dom.js';
import { acceptProposals, predict, showProposals } from './annotator-proposals.js';
import { nextOpenScene } from './annotator-logic.js';
import {
  fitViews,
  info,
  refresh,
  restore,
  saver,
  selectScene,
  showLabels,
  stepScene,
  tree,
} from './annotator-scene.js';
import { canvas, page, undoStack, views } from './annotator-state.js';
import { STATUS_TEXT } from './annotator-tree.js';

/** Zoom step of the `+` and `-` keys. */
const ZOOM_STEP = 1.25;

/**
 * Adds a grasp-sized label of `kind` at the pointer when it is over a view (keys `1`/`2`), else in the middle of
 * the current view (the toolbar's buttons), kept inside the image.
 */
function addLabel(kind) {
  if (!page.scene) return;
  const at = canvas.pointer && views[canvas.pointer.view] ? canvas.pointer : null;
  const view = at ? views[at.view] : (page.lastView ?? views.depth);
  const [x, y] = at ? toImage(canvas.viewport, at.x, at.y) : toImage(canvas.viewport, view.width / 2, view.height / 2);
  const rect = new GraspRect({ cx: x, cy: y, w: DEFAULT_GRASP.w, h: DEFAULT_GRASP.h, kind });
  rect.set(clampCenter(rect, page.scene.width, page.scene.height));
  canvas.add(rect); // emits object:added → commit
}

/** Nudges the selection by whole pixels; it stops at the image border like a drag. */
function nudge(dx, dy) {
  const rect = canvas.selected;
  if (!rect) return;
  const next = { ...rect.toJSON(), cx: rect.cx + dx, cy: rect.cy + dy };
  const moved = clampCenter(next, canvas.imageWidth, canvas.imageHeight);
  canvas.modify(rect, moved, 'nudge');
}

/** Zooms all views about the middle of the view the pointer was last over. */
function zoom(factor) {
  if (!page.scene) return;
  const view = page.lastView ?? views.depth;
  canvas.zoomAt(view.width / 2, view.height / 2, factor);
}

/** "Done & next": marks the scene done, then opens the next scene in the tree that is not done yet. */
async function doneAndNext() {
  if (!page.scene) return;
  const id = page.scene.id;
  if (!(await markStatus('done'))) return;
  const next = nextOpenScene(tree.order(), tree.scenes, id);
  if (next === null) {
    say('Marked done; every scene after this one is done too.', 'ok');
    return;
  }
  await selectScene(next).catch(() => {});
}

/** Sets the scene's status (after saving its labels); resolves whether it did. */
async function markStatus(status) {
  if (!page.scene) return false;
  if ((saver.dirty || saver.inFlight) && !(await saver.save())) {
    say('Save the labels first (see above), then mark the scene.', 'warn');
    return false;
  }
  try {
    const fresh = await api('PUT', `/api/scenes/${page.scene.id}/status`, { status });
    tree.update(fresh);
    if (page.scene?.id !== fresh.id) return false;
    page.scene = { ...page.scene, ...fresh };
    refresh();
    say(`“${fresh.name}” marked ${STATUS_TEXT[fresh.status] ?? fresh.status}.`, 'ok');
    return true;
  } catch (err) {
    say(`Cannot change the status: ${err.message}`, 'error');
    return false;
  }
}

async function reloadTheirs() {
  if (!page.scene) return;
  const version = saver.conflict?.version;
  const ok = window.confirm(
    `Discard your unsaved changes to “${page.scene.name}” and load the labels saved elsewhere` +
      ' (another tab or annotator)' +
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
  // Done toggles: a done scene goes back to in progress (editing alone never un-does a scene).
  'mark-done': () => markStatus(page.scene?.status === 'done' ? 'in_progress' : 'done'),
  'done-next': doneAndNext,
  'next-scene': () => stepScene(1),
  'previous-scene': () => stepScene(-1),
  'zoom-in': () => zoom(ZOOM_STEP),
  'zoom-out': () => zoom(1 / ZOOM_STEP),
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

/** True when the key event belongs to the scene tree (it walks its own list with the arrows). */
function inTree(target) {
  return target instanceof HTMLElement && !!target.closest('#tree');
}

/** Space held: a left drag pans. Released or the window left: drags draw again. */
export function onKeyUp(e) {
  if (e.key === ' ') canvas.spaceHeld = false;
}

export function onKeyDown(e) {
  if (e.defaultPrevented) return; // a widget (the tree, the info panel) handled it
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
    else if (isTyping(e.target)) {
      info.show(); // Esc leaves the field without applying what was typed
      e.target.blur();
    } else canvas.setActive(null);
    return;
  }
  if (isTyping(e.target)) return;
  if (mod && key === 'Enter') {
    e.preventDefault();
    run('done-next');
    return;
  }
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
  if (key === ' ') {
    // Space+drag pans; on a focused button Space keeps its meaning (press it).
    if (e.target instanceof HTMLElement && e.target.closest('button, summary, [role="treeitem"]')) return;
    e.preventDefault();
    canvas.spaceHeld = true;
    return;
  }
  if (key === 'Tab') {
    // Tab walks the labels while the views have the keys; from a control it moves focus as usual.
    if (e.target instanceof HTMLElement && e.target !== document.body) return;
    if (!canvas.objects.length) return;
    e.preventDefault();
    canvas.cycleSelection(e.shiftKey ? -1 : 1);
    refresh();
    return;
  }
  if (inTree(e.target)) return;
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
    '+': 'zoom-in',
    '=': 'zoom-in',
    '-': 'zoom-out',
    d: 'next-scene',
    PageDown: 'next-scene',
    a: 'previous-scene',
    PageUp: 'previous-scene',
  };
  if (key in keys) {
    e.preventDefault();
    run(keys[key]);
  }
}
