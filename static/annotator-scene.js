/**
 * The selected scene and the widgets around it: the scene tree, the info panel and the saver; the undo steps;
 * `refresh`, which brings the toolbar, the save state and the title up to date; loading a scene (labels,
 * images, ground-truth polling) and moving to the next or previous one; the first edit of an unlabeled scene
 * marks it "in progress".
 *
 * It imports annotator-proposals.js; that module asks for a refresh through `changed()` in annotator-state.js,
 * where `refresh` is registered below, so the two do not import each other.
 */
import { GraspRect } from './editor.js';
import { api, loadImage } from './annotator-api.js';
import { $, say } from './annotator-dom.js';
import { neighbourScene, recolorGraspable, saveErrorText } from './annotator-logic.js';
import { InfoPanel } from './annotator-panel.js';
import { effectiveModel, showProposals, syncModels } from './annotator-proposals.js';
import { Saver } from './annotator-saver.js';
import { VIEWS, canvas, page, undoStack, views, whenChanged } from './annotator-state.js';
import { SceneTree } from './annotator-tree.js';

/** While the ground truth is being computed, poll the scene this often. */
const GT_POLL_MS = 1000;

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

export const tree = new SceneTree($('#tree'), (id) => selectScene(id).catch(() => {}));
export const info = new InfoPanel($('#info'), canvas);
export const saver = new Saver({
  labels: () => canvas.objects.map((o) => o.toLabel()),
  onChange: refresh,
  onSaved(resp) {
    say(`Saved — version ${resp.version}, ${resp.labels.length} label${resp.labels.length === 1 ? '' : 's'}.`, 'ok');
    refreshSceneMeta(saver.sceneId);
  },
  onConflict(version) {
    $('#conflict-text').textContent =
      `Another tab or annotator saved this scene (version ${version ?? '?'}). ` +
      '“Keep mine” overwrites their labels with yours; “Reload theirs” drops your changes.';
    $('#conflict').hidden = false;
    const choose = 'Choose “Reload theirs” or “Keep mine” (overwrites theirs).';
    say(`Not saved: someone else saved this scene meanwhile. ${choose}`, 'warn');
  },
  onError(err) {
    const index = err.problem?.label_index;
    if (err.status === 422 && Number.isInteger(index) && canvas.objects[index]) {
      canvas.setActive(canvas.objects[index]);
      say(saveErrorText(index, err.message), 'error');
    } else {
      say(`Not saved: ${err.message}`, 'error');
    }
  },
});

/** A snapshot of the labels for the undo stack. */
const snapshot = () => canvas.objects.map((o) => o.toJSON());

/** Records the current labels as one undo step and marks them unsaved; an unlabeled scene is now in progress. */
export function commit() {
  undoStack.push(snapshot());
  saver.touch();
  info.show();
  if (page.scene?.status === 'unlabeled') markInProgress(page.scene.id);
}

/** The first edit of an unlabeled scene marks it "in progress" (once; a failure only costs the mark). */
async function markInProgress(id) {
  if (page.statusAsked === id) return;
  page.statusAsked = id;
  try {
    const fresh = await api('PUT', `/api/scenes/${id}/status`, { status: 'in_progress' });
    tree.update(fresh);
    if (page.scene?.id === fresh.id) {
      page.scene = { ...page.scene, status: fresh.status };
      refresh();
    }
  } catch {
    page.statusAsked = null; // ask again on the next edit
  }
}

/** Puts a snapshot back (undo/redo), keeping the selected index where it still exists. */
export function restore(state) {
  const index = canvas.selectedIndex;
  canvas.setObjects(
    state.map((s) => new GraspRect(s)),
    index < state.length ? index : -1,
  );
  saver.touch();
  info.show();
}

/** Updates buttons, the save state and the document title from the current state. */
export function refresh() {
  const hasScene = page.scene !== null;
  const state = saver.state;
  const saveState = $('#save-state');
  saveState.textContent = state;
  saveState.dataset.state = state;
  const button = (action) => document.querySelector(`#toolbar [data-action="${action}"]`);
  for (const action of ['add-positive', 'add-negative', 'save', 'mark-done', 'fit']) {
    button(action).disabled = !hasScene;
  }
  button('remove').disabled = !canvas.selected;
  button('predict').disabled = !hasScene || page.predicting || !effectiveModel();
  button('predict').setAttribute('aria-busy', String(page.predicting)); // same text: the toolbar must not reflow
  button('accept-proposals').disabled = !hasScene || !canvas.proposals.length;
  button('clear-proposals').disabled = !canvas.proposals.length;
  button('undo').disabled = !undoStack.canUndo;
  button('redo').disabled = !undoStack.canRedo;
  button('mark-done').setAttribute('aria-pressed', String(page.scene?.status === 'done'));
  if (!saver.conflict) $('#conflict').hidden = true;
  const order = tree.order();
  const at = page.scene ? order.indexOf(page.scene.id) : -1;
  $('#scene-nav [data-action="previous-scene"]').disabled = at <= 0;
  $('#scene-nav [data-action="next-scene"]').disabled = at < 0 || at >= order.length - 1;
  button('done-next').disabled = !hasScene;
  $('#scene-position').textContent = at >= 0 ? `scene ${at + 1} of ${order.length}` : '';
  const mark = saver.dirty || saver.conflict ? '● ' : '';
  document.title = `${mark}${page.scene ? `${page.scene.name} — ` : ''}grasplab annotator`;
}

whenChanged(refresh);

/** Re-reads one scene's metadata (status, label count) into the tree after the server changed it. */
async function refreshSceneMeta(id) {
  try {
    const fresh = await api('GET', `/api/scenes/${id}`);
    tree.update(fresh);
    if (page.scene?.id === fresh.id) {
      page.scene = { ...page.scene, ...fresh };
      refresh();
    }
  } catch {
    // the tree shows slightly stale counts until the next refresh; nothing is lost
  }
}

/** Loads the tree of folders and scenes. */
export async function loadTree() {
  try {
    const data = await api('GET', '/api/scenes');
    tree.render(data.folders ?? []);
    return data.folders ?? [];
  } catch (err) {
    say(`Cannot list scenes: ${err.message}`, 'error');
    return [];
  }
}

/**
 * Opens the scene `step` places after the current one in the tree (-1: before).
 * @returns {Promise<boolean>} whether another scene was loaded
 */
export async function stepScene(step) {
  const id = neighbourScene(tree.order(), page.scene?.id, step);
  if (id === null) {
    say(step > 0 ? 'This is the last scene.' : 'This is the first scene.');
    return false;
  }
  return selectScene(id).catch(() => false);
}

/** Fits the image and every label into the views (they share one viewport, so the smallest view decides). */
export function fitViews() {
  const list = Object.values(views);
  const w = Math.min(...list.map((v) => v.width));
  const h = Math.min(...list.map((v) => v.height));
  if (w > 0 && h > 0) canvas.fit(w, h);
}

/**
 * Asks to leave the current scene: saves first; when that fails, the annotator decides.
 * @returns {Promise<boolean>} whether leaving is fine
 */
async function leaveScene() {
  if (!page.scene || (!saver.dirty && !saver.inFlight)) return true;
  say('Saving before switching scenes…');
  if (await saver.save()) return true;
  const why = saver.conflict ? 'someone else saved this scene meanwhile' : 'the save failed';
  return window.confirm(`Your changes to “${page.scene.name}” are not saved (${why}).\n\nDiscard them and switch scenes?`);
}

/** Shows `labels` (API shape) as the freshly loaded, saved state of the current scene. */
export function showLabels(data) {
  canvas.setObjects((data.labels ?? []).map((l) => GraspRect.fromLabel(l)));
  undoStack.reset(snapshot());
  saver.reset(page.scene.id, data.version);
  info.show();
}

/**
 * Selects a scene: loads its metadata, labels and images.
 * @param {number|string} id
 * @returns {Promise<boolean>} resolves when images and labels are loaded (true), or false when the switch was
 *   declined or superseded by another; the ground-truth view may still be waiting for the server.
 */
export async function selectScene(id) {
  id = Number(id);
  page.sceneRequested = true;
  if (!(await leaveScene())) {
    say('Stayed on the current scene.');
    return false;
  }
  const token = ++page.loadToken;
  showProposals([]); // they belong to the scene we are leaving
  say('Loading scene…');
  let meta;
  let labels;
  try {
    [meta, labels] = await Promise.all([api('GET', `/api/scenes/${id}`), api('GET', `/api/scenes/${id}/labels`)]);
  } catch (err) {
    if (token === page.loadToken) say(`Cannot load scene ${id}: ${err.message}`, 'error');
    throw err;
  }
  if (token !== page.loadToken) return false;

  page.scene = meta;
  syncModels(); // before the labels: their live score uses this scene's model
  canvas.setImageSize(meta.width, meta.height);
  showLabels(labels);
  fitViews();
  if (tree.has(id)) tree.update(meta);
  else loadTree(); // a scene made after the page loaded
  tree.select(id);
  history.replaceState(null, '', `#scene=${id}`);
  $('#scene-name').textContent = `${meta.folder ? `${meta.folder} / ` : ''}${meta.name} · ${meta.width}×${meta.height}`;
  refresh();

  await Promise.all(VIEWS.map((v) => loadView(v, meta, token)));
  if (token !== page.loadToken) return false;
  const n = labels.labels?.length ?? 0;
  say(`Loaded “${meta.name}”: ${n} label${n === 1 ? '' : 's'}, version ${labels.version}.`);
  return true;
}

/** Loads one view's image, or shows why there is none. */
async function loadView(v, meta, token) {
  const view = views[v.name];
  if (v.name === 'gt') return loadGroundTruth(meta, token);
  const channels = meta.channels ?? ['depth', 'ir', 'rgb'];
  if (!channels.includes(v.channel)) {
    view.setImage(null, `no ${v.caption} channel`);
    return;
  }
  view.setImage(null, 'loading…');
  try {
    const img = await loadImage(`/api/scenes/${meta.id}/${v.file}`);
    if (token === page.loadToken) view.setImage(img);
  } catch {
    if (token === page.loadToken) view.setImage(null, `${v.caption} image unavailable`);
  }
}

/** Loads the ground-truth overlay, polling the scene every second while it is still being computed. */
async function loadGroundTruth(meta, token) {
  const view = views.gt;
  let state = meta.ground_truth ?? 'ready';
  if (state === 'pending') {
    view.setImage(null, 'computing ground truth…');
    pollGroundTruth(meta.id, token); // not awaited: the scene is usable meanwhile
    return;
  }
  if (state === 'failed') {
    view.setImage(null, 'ground truth failed');
    return;
  }
  view.setImage(null, 'loading…');
  try {
    // The query string keeps a 404/409 answered while it was pending out of the picture.
    const img = await loadImage(`/api/scenes/${meta.id}/gt.png?t=${Date.now()}`);
    if (token === page.loadToken) view.setImage(recolored(img));
  } catch {
    if (token === page.loadToken) view.setImage(null, 'ground truth unavailable');
  }
}

/** The overlay with its graspable green repainted (annotator-logic.js GT_COLOR), apart from positive labels. */
function recolored(img) {
  const c = document.createElement('canvas');
  c.width = img.naturalWidth;
  c.height = img.naturalHeight;
  const ctx = c.getContext('2d');
  ctx.drawImage(img, 0, 0);
  try {
    const data = ctx.getImageData(0, 0, c.width, c.height);
    recolorGraspable(data.data);
    ctx.putImageData(data, 0, 0);
  } catch {
    return img; // a tainted canvas cannot be read: show the overlay as it is
  }
  return c;
}

async function pollGroundTruth(id, token) {
  while (token === page.loadToken) {
    await sleep(GT_POLL_MS);
    if (token !== page.loadToken) return;
    let fresh;
    try {
      fresh = await api('GET', `/api/scenes/${id}`);
    } catch {
      continue; // a hiccup: ask again next second
    }
    if (token !== page.loadToken) return;
    tree.update(fresh);
    page.scene = { ...page.scene, ground_truth: fresh.ground_truth };
    if (fresh.ground_truth !== 'pending') {
      await loadGroundTruth(fresh, token);
      return;
    }
  }
}
