/**
 * grasplab annotator: the page around the editor (./editor.js), and the module the page loads.
 *
 * The page's pieces are modules of their own, flat beside this one (the server serves /static/{file}):
 *  - annotator-api.js: the JSON API client;
 *  - annotator-dom.js: `$` and the status bar;
 *  - annotator-state.js: the one `GraspCanvas`, its views, the undo stack, what is selected or in flight;
 *  - annotator-tree.js, annotator-saver.js, annotator-panel.js, annotator-score.js, annotator-filters.js: the
 *    scene tree, the saver (versioned PUT, autosave, conflicts), the info panel, the live score of the selected
 *    label, per-view brightness/contrast;
 *  - annotator-scene.js: those widgets on this page, the toolbar's refresh, and loading a scene;
 *  - annotator-models.js, annotator-proposals.js: which model reads which scene, the model selector, "predict";
 *  - annotator-commands.js: the commands behind buttons and keys.
 * This one wires the views and the page's events, starts everything, and sets `window.grasplab`, the hooks
 * browser tests drive.
 *
 * One `GraspCanvas` holds the labels and the viewport; the four `<canvas data-view>` elements are views of it,
 * so whatever happens on one shows on all four as it happens.
 */
import { toImage } from './editor.js';
import { onKeyDown, onKeyUp, run, toggleHelp } from './annotator-commands.js';
import { $ } from './annotator-dom.js';
import { setupFilters } from './annotator-filters.js';
import {
  acceptProposals,
  effectiveModel,
  liveScore,
  loadModels,
  pickModel,
  proposalTip,
} from './annotator-proposals.js';
import { commit, fitViews, info, loadTree, refresh, saver, selectScene } from './annotator-scene.js';
import { VIEWS, canvas, page, views } from './annotator-state.js';

function setupViews() {
  for (const { name } of VIEWS) {
    const el = document.querySelector(`canvas[data-view="${name}"]`);
    const view = canvas.attach(el, name);
    views[name] = view;
    new ResizeObserver(() => {
      if (view.resize() && !canvas.viewportTouched && page.scene) fitViews();
    }).observe(el);
    el.addEventListener('pointermove', (e) => {
      page.lastView = view;
      const r = el.getBoundingClientRect();
      const [x, y] = toImage(canvas.viewport, e.clientX - r.left, e.clientY - r.top);
      $('#cursor-pos').textContent = page.scene ? `x ${Math.round(x)}  y ${Math.round(y)}` : '';
      hoverTip(e.clientX - r.left, e.clientY - r.top, e.clientX, e.clientY);
    });
    el.addEventListener('pointerleave', () => hoverTip());
    el.addEventListener('pointerdown', () => hoverTip());
  }
  canvas.on('viewport:changed', ({ viewport }) => {
    $('#zoom').textContent = `${Math.round(viewport.scale * 100)}%`;
  });
  setupFilters(views);
  // Live events keep the info panel in step with a drag; the end of every edit is one undo step.
  for (const name of ['object:moving', 'object:scaling', 'object:rotating', 'selection:created', 'selection:updated', 'selection:cleared']) {
    canvas.on(name, () => {
      info.show();
      refresh();
    });
  }
  for (const name of ['object:modified', 'object:added', 'object:removed']) canvas.on(name, commit);
  // The live score follows the selection and every finished edit of it; a drag in progress makes it stale.
  for (const name of ['selection:created', 'selection:updated', 'selection:cleared']) {
    canvas.on(name, () => liveScore.schedule());
  }
  canvas.on('object:modified', ({ target }) => target === canvas.selected && liveScore.schedule());
  for (const name of ['object:moving', 'object:scaling', 'object:rotating']) {
    canvas.on(name, () => liveScore.invalidate());
  }
  canvas.on('proposal:picked', ({ index }) => {
    acceptProposals([index]);
    refresh();
  });
}

/** Shows the score of the proposal under the pointer (screen point `sx, sy` of a view) beside it, or hides it. */
function hoverTip(sx, sy, clientX, clientY) {
  const tip = $('#hover-tip');
  const found = sx === undefined || canvas.drag ? null : canvas.pick(sx, sy);
  const p = found?.proposal !== undefined ? canvas.proposals[found.proposal] : null;
  if (!p) {
    tip.hidden = true;
    return;
  }
  tip.textContent = proposalTip(p);
  tip.hidden = false;
  tip.style.left = `${Math.min(clientX + 14, window.innerWidth - tip.offsetWidth - 4)}px`;
  tip.style.top = `${Math.max(4, clientY - 28)}px`;
}

function setupPage() {
  document.addEventListener('click', (e) => {
    const el = e.target.closest('[data-action]');
    if (el && !el.disabled) {
      e.preventDefault();
      // A button clicked with the pointer gives the keys back to the views (Space then pans, it does not press
      // the button again); one pressed from the keyboard keeps the focus.
      if (e.detail > 0 && el !== document.body) el.blur();
      run(el.dataset.action);
    }
  });
  $('#shortcuts').addEventListener('click', (e) => e.target.id === 'shortcuts' && toggleHelp(false));
  document.addEventListener('keydown', onKeyDown);
  document.addEventListener('keyup', onKeyUp);
  window.addEventListener('blur', () => (canvas.spaceHeld = false)); // the key-up may never come
  $('#model').addEventListener('change', (e) => {
    pickModel(e.target.value);
    e.target.blur(); // give the keys back to the editor
  });
  window.addEventListener('beforeunload', (e) => {
    if (saver.dirty || saver.inFlight || saver.conflict) {
      e.preventDefault();
      e.returnValue = ''; // older browsers need it set to show the prompt
    }
  });
}

async function start() {
  setupViews();
  setupPage();
  info.show();
  refresh();
  loadModels(); // not awaited: the models may still be loading on the server
  const folders = await loadTree();
  if (page.sceneRequested) return;
  const fromUrl = Number(new URLSearchParams(location.hash.slice(1)).get('scene'));
  const first = folders.flatMap((f) => f.scenes)[0]?.id;
  const id = Number.isInteger(fromUrl) && fromUrl > 0 ? fromUrl : first;
  if (id !== undefined) selectScene(id).catch(() => {});
}

/**
 * Hooks for browser tests. Labels come in the API's shape; `viewToClient` gives client coordinates for an
 * image point on a view, to aim real mouse events.
 */
window.grasplab = {
  labels: () => canvas.objects.map((o) => o.toLabel()),
  scene: () => (page.scene ? { id: page.scene.id, width: page.scene.width, height: page.scene.height } : null),
  selectScene: (id) => selectScene(id),
  version: () => saver.version,
  selected: () => canvas.selectedIndex,
  proposals: () => canvas.proposals.map((p) => ({ ...p })),
  status: () => page.scene?.status ?? null,
  viewport: () => ({ ...canvas.viewport }),
  /** Sets the zoom (screen px per image px) with image point (x, y) in the middle of the views. */
  zoomTo: (scale, x, y) => {
    const v = views.ir;
    canvas.setViewport({ scale, tx: v.width / 2 - x * scale, ty: v.height / 2 - y * scale });
  },
  model: () => effectiveModel(),
  viewToClient: (view, x, y) => {
    if (!views[view]) throw new Error(`no view "${view}" (ir, depth, rgb, gt)`);
    return views[view].imageToClient(x, y);
  },
};

start();
