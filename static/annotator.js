/**
 * grasplab annotator: the page around the editor (./editor.js).
 *
 * Pieces, top to bottom: the JSON API client; the scene tree; the saver (versioned PUT, autosave, conflicts);
 * the info panel; the model's live score of the selected label; per-view brightness/contrast; scene loading
 * (images, labels, ground-truth polling); the models and "predict" (grasp proposals drawn over the views,
 * clicked into labels); the commands behind buttons and keys; and `window.grasplab`, the hooks browser tests
 * drive.
 *
 * One `GraspCanvas` holds the labels and the viewport; the four `<canvas data-view>` elements are views of it,
 * so whatever happens on one shows on all four as it happens.
 */
import { GraspCanvas, GraspRect, History, MIN_SIZE, graspAxis, proposalRect, toImage } from './editor.js';

/** Autosave this long after the last modification. */
const AUTOSAVE_MS = 1500;
/** After a network or server error, try again after this long. */
const RETRY_MS = 5000;
/** While the ground truth is being computed, poll the scene this often. */
const GT_POLL_MS = 1000;
/** Size of a label made by the add buttons, image px. */
const NEW_LABEL = { w: 60, h: 30 };
/** Score the selected label this long after it last changed (a burst of nudges costs one request). */
const SCORE_DEBOUNCE_MS = 150;
/** An error in place of the live score stays this long. */
const SCORE_ERROR_MS = 4000;
/** While the server's models are still loading, ask for the list again after this long (unless told). */
const MODELS_RETRY_MS = 2000;

/** The four views, in page order. `channel` is the SCENE.channels entry the image needs (none for gt). */
const VIEWS = [
  { name: 'ir', caption: 'IR', channel: 'ir', file: 'ir.png' },
  { name: 'depth', caption: 'Depth', channel: 'depth', file: 'depth.png' },
  { name: 'rgb', caption: 'RGB', channel: 'rgb', file: 'rgb.png' },
  { name: 'gt', caption: 'Ground truth', channel: null, file: 'gt.png' },
];

const STATUS_TEXT = { unlabeled: 'unlabeled', in_progress: 'in progress', done: 'done' };

const $ = (selector, root = document) => root.querySelector(selector);
const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

// ---------------------------------------------------------------------------------------------------------------
// API client
// ---------------------------------------------------------------------------------------------------------------

/**
 * A failed request: `status` (0 for a network failure), the problem+json body (`title`, `detail`, …) and
 * `retryAfter`, the seconds of a 503's `Retry-After` header (null without one).
 */
class ApiError extends Error {
  constructor(status, problem, retryAfter = null) {
    super(problem.detail || problem.title || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
    this.retryAfter = retryAfter;
  }
}

/** The session's anti-CSRF token, once signed in on a server with API tokens (kept for the tab's life). */
let csrfToken = sessionStorage.getItem('grasplab.csrf');

/**
 * Signs in with an API token (asked for once) so the browser gets its HttpOnly session cookie; the
 * CSRF token it answers goes with every state-changing request. Resolves false if the user gives none.
 */
async function signIn(reason) {
  const token = window.prompt(`${reason}\n\nThis server needs an API token (annotate or admin scope):`);
  if (!token) return false;
  const res = await fetch('/api/session', {
    method: 'POST',
    headers: { 'Content-Type': 'application/json', Accept: 'application/json' },
    body: JSON.stringify({ token }),
  });
  if (!res.ok) return signIn('That token was not accepted.');
  const data = await res.json();
  csrfToken = data.csrf;
  if (csrfToken) sessionStorage.setItem('grasplab.csrf', csrfToken);
  return true;
}

/**
 * Sends a JSON request and returns the parsed body; throws `ApiError` on any failure. A 401 asks for
 * an API token once and retries.
 * @param {string} method
 * @param {string} path
 * @param {object} [body]
 */
async function api(method, path, body, retried = false) {
  const init = { method, headers: { Accept: 'application/json' }, cache: 'no-store' };
  if (body !== undefined) {
    init.headers['Content-Type'] = 'application/json';
    init.body = JSON.stringify(body);
  }
  if (csrfToken && method !== 'GET') init.headers['X-CSRF-Token'] = csrfToken;
  let res;
  try {
    res = await fetch(path, init);
  } catch (err) {
    throw new ApiError(0, { title: 'Network error', detail: `Cannot reach the server (${err.message}).` });
  }
  if (res.status === 401 && !retried && (await signIn('Sign in to grasplab.'))) {
    return api(method, path, body, true);
  }
  const text = await res.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    data = null; // an error page that is not JSON: fall back to its text below
  }
  if (!res.ok) {
    const problem = data && typeof data === 'object' ? data : { title: res.statusText, detail: text.slice(0, 200) };
    const retry = Number.parseInt(res.headers.get('Retry-After') ?? '', 10);
    throw new ApiError(
      res.status,
      { ...problem, detail: problem.detail || problem.title || `HTTP ${res.status}` },
      Number.isFinite(retry) ? retry : null,
    );
  }
  return data;
}

/** Loads an image; rejects when it does not decode (404, 409, …). */
function loadImage(url) {
  return new Promise((resolve, reject) => {
    const img = new Image();
    img.onload = () => resolve(img);
    img.onerror = () => reject(new Error(`cannot load ${url}`));
    img.src = url;
  });
}

// ---------------------------------------------------------------------------------------------------------------
// Status bar
// ---------------------------------------------------------------------------------------------------------------

/** Shows a message in the status bar; `level` is info, ok, warn or error. */
function say(text, level = 'info') {
  const el = $('#status-text');
  el.textContent = text;
  el.dataset.level = level;
}

// ---------------------------------------------------------------------------------------------------------------
// Scene tree
// ---------------------------------------------------------------------------------------------------------------

/** Folders and scenes on the left; each item shows the scene's status and label count. */
class SceneTree {
  /**
   * @param {HTMLElement} el
   * @param {(id:number) => void} onSelect
   */
  constructor(el, onSelect) {
    this.el = el;
    /** @type {Map<number, object>} */
    this.scenes = new Map();
    this.selectedId = null;
    const pick = (e) => {
      const item = e.target.closest('[data-scene-id]');
      if (item) onSelect(Number(item.dataset.sceneId));
    };
    el.addEventListener('click', pick);
    el.addEventListener('keydown', (e) => {
      if (e.key === 'Enter' || e.key === ' ') {
        e.preventDefault();
        pick(e);
      }
    });
  }

  has(id) {
    return this.scenes.has(id);
  }

  /** Rebuilds the tree from `GET /api/scenes`. */
  render(folders) {
    this.scenes.clear();
    this.el.replaceChildren();
    if (!folders.length) {
      const empty = document.createElement('p');
      empty.className = 'tree-empty';
      empty.textContent = 'No scenes yet.';
      this.el.append(empty);
      return;
    }
    for (const folder of folders) {
      const details = document.createElement('details');
      details.className = 'folder';
      details.open = true;
      const summary = document.createElement('summary');
      const name = document.createElement('span');
      name.textContent = folder.name || '(no folder)';
      const count = document.createElement('span');
      count.className = 'folder-count';
      count.textContent = String(folder.scenes.length);
      summary.append(name, count);
      const list = document.createElement('ul');
      list.setAttribute('role', 'group');
      for (const scene of folder.scenes) {
        const item = document.createElement('li');
        item.className = 'scene';
        item.tabIndex = 0;
        item.setAttribute('role', 'treeitem');
        item.dataset.sceneId = String(scene.id);
        list.append(item);
        this.scenes.set(scene.id, scene);
        this.#fill(item, scene);
      }
      details.append(summary, list);
      this.el.append(details);
    }
    this.select(this.selectedId);
  }

  /** Refreshes one scene's item (status, label count, ground truth). */
  update(scene) {
    if (!this.scenes.has(scene.id)) return;
    this.scenes.set(scene.id, scene);
    const item = this.#item(scene.id);
    if (item) this.#fill(item, scene);
  }

  /** Highlights the selected scene. */
  select(id) {
    this.selectedId = id;
    for (const item of this.el.querySelectorAll('[data-scene-id]')) {
      const on = Number(item.dataset.sceneId) === id;
      item.classList.toggle('selected', on);
      item.setAttribute('aria-selected', String(on));
      if (on) item.scrollIntoView({ block: 'nearest' });
    }
  }

  #item(id) {
    return this.el.querySelector(`[data-scene-id="${Number(id)}"]`);
  }

  #fill(item, scene) {
    const status = STATUS_TEXT[scene.status] ?? scene.status ?? '';
    const count = scene.label_count ?? 0;
    const gt = { pending: ' · GT…', failed: ' · GT failed' }[scene.ground_truth] ?? '';
    const dot = document.createElement('span');
    dot.className = 'status-dot';
    dot.dataset.status = scene.status ?? '';
    const name = document.createElement('span');
    name.className = 'scene-name';
    name.textContent = scene.name;
    const meta = document.createElement('span');
    meta.className = 'scene-meta';
    meta.textContent = `${status} · ${count} label${count === 1 ? '' : 's'}${gt}`;
    item.replaceChildren(dot, name, meta);
    item.title = `${scene.name} — ${scene.width}×${scene.height}, ${status}, ${count} labels`;
  }
}

// ---------------------------------------------------------------------------------------------------------------
// Saving: one PUT at a time with the version last held; autosave; conflicts are the annotator's decision
// ---------------------------------------------------------------------------------------------------------------

/**
 * Tracks unsaved edits by revision numbers (edits made while a PUT is in flight stay unsaved) and saves them.
 * It never overwrites another save on its own: a 409 stops autosave until the annotator picks "Keep mine"
 * (re-PUT with the server's version) or "Reload theirs" (the caller resets it after loading theirs).
 */
class Saver {
  /**
   * @param {{labels: () => object[], onChange: () => void, onSaved: (resp:object) => void,
   *          onConflict: (version:number|null) => void, onError: (err:ApiError) => void}} hooks
   */
  constructor(hooks) {
    this.hooks = hooks;
    this.epoch = 0;
    this.timer = 0;
    this.#clear(null, null);
  }

  /** Starts over for a freshly loaded label list (`sceneId` null: no scene). */
  reset(sceneId, version) {
    this.#clear(sceneId, version);
    this.hooks.onChange();
  }

  #clear(sceneId, version) {
    clearTimeout(this.timer);
    this.epoch++; // a PUT still in flight belongs to the past and is ignored when it lands
    this.sceneId = sceneId;
    this.version = version;
    this.revision = 0;
    this.savedRevision = 0;
    this.inFlight = null;
    /** @type {{version:number|null}|null} */
    this.conflict = null;
    this.paused = false; // after a 4xx other than 409: wait for the next edit instead of retrying in a loop
  }

  get dirty() {
    return this.revision !== this.savedRevision;
  }

  /** What #save-state shows. */
  get state() {
    if (this.conflict) return 'conflict';
    if (this.inFlight) return 'saving';
    return this.dirty ? 'unsaved' : 'saved';
  }

  /** Records a modification and (re)starts the autosave countdown. */
  touch() {
    this.revision++;
    this.paused = false;
    this.#schedule(AUTOSAVE_MS);
    this.hooks.onChange();
  }

  /**
   * Saves now (waiting for a PUT already in flight first).
   * @returns {Promise<boolean>} true when everything is saved
   */
  async save() {
    clearTimeout(this.timer);
    const epoch = this.epoch;
    if (this.sceneId === null) return true;
    while (this.inFlight) await this.inFlight; // each PUT needs the version the previous one returned
    if (epoch !== this.epoch || this.conflict) return false;
    if (!this.dirty) return true;
    const body = {
      version: this.version,
      labels: this.hooks.labels().map((l) => ({ class: l.class, points: l.points })),
    };
    this.inFlight = this.#put(this.sceneId, body, this.revision, epoch);
    this.hooks.onChange();
    await this.inFlight;
    return epoch === this.epoch && !this.dirty;
  }

  /** "Keep mine": re-PUT the local labels over the version the conflict reported. */
  async keepMine() {
    if (!this.conflict) return this.save();
    let version = this.conflict.version;
    if (version === null) version = (await api('GET', `/api/scenes/${this.sceneId}/labels`)).version;
    this.version = version;
    this.conflict = null;
    this.hooks.onChange();
    return this.save();
  }

  #schedule(ms) {
    clearTimeout(this.timer);
    if (this.conflict || this.paused || this.sceneId === null || !this.dirty) return;
    this.timer = setTimeout(() => this.save(), ms);
  }

  /** One PUT; never rejects (callers await it as a barrier). */
  async #put(sceneId, body, revision, epoch) {
    let retry = false;
    try {
      const resp = await api('PUT', `/api/scenes/${sceneId}/labels`, body);
      if (epoch !== this.epoch) return;
      this.version = resp.version;
      this.savedRevision = revision;
      this.hooks.onSaved(resp);
    } catch (err) {
      if (epoch !== this.epoch) return;
      if (err.status === 409) {
        this.conflict = { version: Number.isFinite(err.problem.current_version) ? err.problem.current_version : null };
        this.hooks.onConflict(this.conflict.version);
      } else {
        retry = err.status === 0 || err.status === 429 || err.status >= 500;
        this.paused = !retry;
        this.hooks.onError(err);
      }
    } finally {
      if (epoch === this.epoch) {
        this.inFlight = null;
        this.#schedule(retry ? RETRY_MS : AUTOSAVE_MS);
        this.hooks.onChange();
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------------------------
// Info panel: type the selected rectangle's centre, size and angle
// ---------------------------------------------------------------------------------------------------------------

/** Shows the selection's geometry and applies typed values as one undoable edit each. */
class InfoPanel {
  /**
   * @param {HTMLFormElement} form
   * @param {GraspCanvas} canvas
   */
  constructor(form, canvas) {
    this.form = form;
    this.canvas = canvas;
    this.fields = {
      kind: form.elements.namedItem('kind'),
      cx: form.elements.namedItem('cx'),
      cy: form.elements.namedItem('cy'),
      w: form.elements.namedItem('w'),
      h: form.elements.namedItem('h'),
      angle: form.elements.namedItem('angle'),
    };
    form.addEventListener('submit', (e) => e.preventDefault());
    form.addEventListener('change', (e) => this.apply(e.target));
    form.addEventListener('keydown', (e) => {
      if (e.key === 'Enter' && e.target.name in this.fields) {
        e.preventDefault();
        this.apply(e.target);
        e.target.select?.();
      }
    });
  }

  /** Fills the fields from the selection (or empties and disables them). */
  show() {
    const rect = this.canvas.selected;
    const index = this.canvas.selectedIndex;
    const fmt = (v) => String(Math.round(v * 10) / 10);
    for (const el of Object.values(this.fields)) el.disabled = !rect;
    $('#info-index').textContent = rect ? `#${index + 1} of ${this.canvas.objects.length}` : 'no selection';
    if (!rect) {
      for (const [key, el] of Object.entries(this.fields)) if (key !== 'kind') el.value = '';
      $('#info-grasp').textContent = '';
      return;
    }
    this.fields.kind.value = rect.kind;
    this.fields.cx.value = fmt(rect.cx);
    this.fields.cy.value = fmt(rect.cy);
    this.fields.w.value = fmt(rect.w);
    this.fields.h.value = fmt(rect.h);
    this.fields.angle.value = fmt((rect.angle * 180) / Math.PI);
    $('#info-grasp').textContent = rect.kind === 'positive' ? `grasp θ ${fmt((graspAxis(rect).theta * 180) / Math.PI)}°` : '';
  }

  /** Applies one field; an unreadable number puts the current value back. */
  apply(input) {
    const rect = this.canvas.selected;
    const key = input?.name;
    if (!rect || !(key in this.fields)) return;
    if (key === 'kind') {
      this.canvas.modify(rect, { kind: input.value }, 'info');
      return;
    }
    const value = Number.parseFloat(input.value);
    if (!Number.isFinite(value)) {
      this.show();
      return;
    }
    const props = {
      cx: { cx: value },
      cy: { cy: value },
      w: { w: Math.max(MIN_SIZE, value) }, // a typed size keeps the centre
      h: { h: Math.max(MIN_SIZE, value) },
      angle: { angle: (value * Math.PI) / 180 },
    }[key];
    if (!this.canvas.modify(rect, props, 'info')) this.show();
  }
}

// ---------------------------------------------------------------------------------------------------------------
// Live score: what the model thinks of the selected label's grasp (its centre, its grasp orientation)
// ---------------------------------------------------------------------------------------------------------------

/**
 * Scores the selected label on the server a moment after it is selected or edited, into `#info-score`. Only the
 * newest request counts: each change bumps a token, and an answer for an older token (an earlier edit, another
 * label, another scene or model) is dropped. Failures show briefly in place of the score; nothing throws.
 */
class LiveScore {
  /**
   * @param {HTMLElement} el
   * @param {GraspCanvas} canvas
   */
  constructor(el, canvas) {
    this.el = el;
    this.canvas = canvas;
    this.token = 0;
    this.timer = 0;
    this.errorTimer = 0;
  }

  /** The selection changed or was edited: forget what is shown and score it again shortly. */
  schedule() {
    const token = this.#bump();
    if (!this.canvas.selected || !scene) {
      this.#show('', '');
      return;
    }
    this.#show('model: …', 'pending');
    this.timer = setTimeout(() => this.#score(token), SCORE_DEBOUNCE_MS);
  }

  /** The selection is being dragged: what is shown no longer holds, and an answer in flight is stale. */
  invalidate() {
    this.#bump();
    if (this.canvas.selected) this.#show('model: …', 'pending');
  }

  #bump() {
    clearTimeout(this.timer);
    clearTimeout(this.errorTimer);
    return ++this.token;
  }

  #show(text, state) {
    this.el.textContent = text;
    this.el.dataset.state = state;
  }

  async #score(token) {
    const rect = this.canvas.selected;
    const sceneId = scene?.id;
    const model = effectiveModel();
    if (!rect || sceneId === undefined) return;
    if (!model) {
      this.#show(models.loaded ? 'model: none fits this scene' : 'model: not loaded yet', 'error');
      return;
    }
    const pose = { x: rect.cx, y: rect.cy, theta: graspAxis(rect).theta };
    try {
      const data = await api('POST', `/api/scenes/${sceneId}/classify`, { poses: [pose], model });
      if (token !== this.token) return;
      const score = data?.scores?.[0]?.score;
      if (!Number.isFinite(score)) throw new ApiError(200, { detail: 'no score in the answer' });
      this.#show(`model: ${score.toFixed(2)} (${data.model ?? model})`, 'ok');
      const deg = ((pose.theta * 180) / Math.PI).toFixed(1);
      this.el.title = `${data.model ?? model} at x ${pose.x.toFixed(1)}, y ${pose.y.toFixed(1)}, θ ${deg}°`;
    } catch (err) {
      if (token !== this.token) return;
      const why = err.status === 503 ? 'server busy, try again' : err.message || 'failed';
      this.#show(`model: ${why}`, 'error');
      this.el.title = err.message ?? '';
      this.errorTimer = setTimeout(() => token === this.token && this.#show('', ''), SCORE_ERROR_MS);
    }
  }
}

// ---------------------------------------------------------------------------------------------------------------
// Per-view brightness and contrast (remembered across scenes and reloads)
// ---------------------------------------------------------------------------------------------------------------

const FILTER_KEY = 'grasplab.view-filters';
/** Sliders run from -100 to 100 on a log scale, neutral in the middle: ±100 is ×4 or ÷4. */
const SLIDER_STEPS_PER_DOUBLING = 50;

function loadFilters() {
  try {
    return JSON.parse(localStorage.getItem(FILTER_KEY)) ?? {};
  } catch {
    return {}; // storage blocked or garbage: start neutral
  }
}

function saveFilters(filters) {
  try {
    localStorage.setItem(FILTER_KEY, JSON.stringify(filters));
  } catch {
    // not remembering slider positions is harmless
  }
}

/** Wires the sliders in each view's caption to its view's image filter. */
function setupFilters(views) {
  const filters = loadFilters();
  for (const { name } of VIEWS) {
    const box = document.querySelector(`[data-view-box="${name}"]`);
    const sliders = box.querySelectorAll('input[data-filter]');
    const current = { brightness: 1, contrast: 1, ...filters[name] };
    const apply = () => {
      views[name].setFilter(current);
      filters[name] = { ...current };
      saveFilters(filters);
    };
    for (const slider of sliders) {
      const key = slider.dataset.filter;
      slider.value = String(Math.round(Math.log2(current[key]) * SLIDER_STEPS_PER_DOUBLING));
      slider.addEventListener('input', () => {
        current[key] = 2 ** (Number(slider.value) / SLIDER_STEPS_PER_DOUBLING);
        apply();
      });
      // Double-click puts a slider back to neutral.
      slider.addEventListener('dblclick', () => {
        slider.value = '0';
        current[key] = 1;
        apply();
      });
    }
    apply();
  }
}

// ---------------------------------------------------------------------------------------------------------------
// The page
// ---------------------------------------------------------------------------------------------------------------

const canvas = new GraspCanvas();
const undoStack = new History();
/** @type {Record<string, import('./editor.js').CanvasView>} */
const views = {};
/** The selected scene (SCENE from the API), or null. */
let scene = null;
/** Bumped on every scene load so that late answers for an earlier scene are dropped. */
let loadToken = 0;
/** True once anything (a click, a test hook, the URL) asked for a scene: the start-up default then stays out. */
let sceneRequested = false;
/** The view the pointer was last over: "the current view" for new labels. */
let lastView = null;
/** The server's loaded models `{name, channels}` and its default; `loaded` once the list has come. */
const models = { loaded: false, default: null, list: [] };
/** The model picked in the toolbar, or null for the server's default. */
let modelChoice = null;
/** True while a multigrasp request is in flight (one at a time). */
let predicting = false;

const tree = new SceneTree($('#tree'), (id) => selectScene(id).catch(() => {}));
const info = new InfoPanel($('#info'), canvas);
const liveScore = new LiveScore($('#info-score'), canvas);
const saver = new Saver({
  labels: () => canvas.objects.map((o) => o.toLabel()),
  onChange: refresh,
  onSaved(resp) {
    say(`Saved — version ${resp.version}, ${resp.labels.length} label${resp.labels.length === 1 ? '' : 's'}.`, 'ok');
    refreshSceneMeta(saver.sceneId);
  },
  onConflict(version) {
    $('#conflict-text').textContent = `Another save happened (version ${version ?? '?'}).`;
    $('#conflict').hidden = false;
    say('Not saved: someone else saved this scene meanwhile. Choose “Reload theirs” or “Keep mine”.', 'warn');
  },
  onError(err) {
    const index = err.problem?.label_index;
    if (err.status === 422 && Number.isInteger(index) && canvas.objects[index]) {
      canvas.setActive(canvas.objects[index]);
      say(`Not saved: label #${index + 1}: ${err.message}`, 'error');
    } else {
      say(`Not saved: ${err.message}`, 'error');
    }
  },
});

/** A snapshot of the labels for the undo stack. */
const snapshot = () => canvas.objects.map((o) => o.toJSON());

/** Records the current labels as one undo step and marks them unsaved. */
function commit() {
  undoStack.push(snapshot());
  saver.touch();
  info.show();
}

/** Puts a snapshot back (undo/redo), keeping the selected index where it still exists. */
function restore(state) {
  const index = canvas.selectedIndex;
  canvas.setObjects(
    state.map((s) => new GraspRect(s)),
    index < state.length ? index : -1,
  );
  saver.touch();
  info.show();
}

/** Updates buttons, the save state and the document title from the current state. */
function refresh() {
  const hasScene = scene !== null;
  const state = saver.state;
  const saveState = $('#save-state');
  saveState.textContent = state;
  saveState.dataset.state = state;
  const button = (action) => document.querySelector(`#toolbar [data-action="${action}"]`);
  for (const action of ['add-positive', 'add-negative', 'save', 'mark-done', 'mark-in-progress', 'fit']) {
    button(action).disabled = !hasScene;
  }
  button('remove').disabled = !canvas.selected;
  button('predict').disabled = !hasScene || predicting || !effectiveModel();
  button('predict').setAttribute('aria-busy', String(predicting)); // same text: the toolbar must not reflow
  button('accept-proposals').disabled = !hasScene || !canvas.proposals.length;
  button('clear-proposals').disabled = !canvas.proposals.length;
  button('undo').disabled = !undoStack.canUndo;
  button('redo').disabled = !undoStack.canRedo;
  button('mark-done').setAttribute('aria-pressed', String(scene?.status === 'done'));
  button('mark-in-progress').setAttribute('aria-pressed', String(scene?.status === 'in_progress'));
  if (!saver.conflict) $('#conflict').hidden = true;
  const mark = saver.dirty || saver.conflict ? '● ' : '';
  document.title = `${mark}${scene ? `${scene.name} — ` : ''}grasplab annotator`;
}

/** Re-reads one scene's metadata (status, label count) into the tree after the server changed it. */
async function refreshSceneMeta(id) {
  try {
    const fresh = await api('GET', `/api/scenes/${id}`);
    tree.update(fresh);
    if (scene?.id === fresh.id) {
      scene = { ...scene, ...fresh };
      refresh();
    }
  } catch {
    // the tree shows slightly stale counts until the next refresh; nothing is lost
  }
}

/** Loads the tree of folders and scenes. */
async function loadTree() {
  try {
    const data = await api('GET', '/api/scenes');
    tree.render(data.folders ?? []);
    return data.folders ?? [];
  } catch (err) {
    say(`Cannot list scenes: ${err.message}`, 'error');
    return [];
  }
}

/** Fits the image into the views (they share one viewport, so the smallest view decides). */
function fitViews() {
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
  if (!scene || (!saver.dirty && !saver.inFlight)) return true;
  say('Saving before switching scenes…');
  if (await saver.save()) return true;
  const why = saver.conflict ? 'someone else saved this scene meanwhile' : 'the save failed';
  return window.confirm(`Your changes to “${scene.name}” are not saved (${why}).\n\nDiscard them and switch scenes?`);
}

/** Shows `labels` (API shape) as the freshly loaded, saved state of the current scene. */
function showLabels(data) {
  canvas.setObjects((data.labels ?? []).map((l) => GraspRect.fromLabel(l)));
  undoStack.reset(snapshot());
  saver.reset(scene.id, data.version);
  info.show();
}

/**
 * Selects a scene: loads its metadata, labels and images.
 * @param {number|string} id
 * @returns {Promise<boolean>} resolves when images and labels are loaded (true), or false when the switch was
 *   declined or superseded by another; the ground-truth view may still be waiting for the server.
 */
async function selectScene(id) {
  id = Number(id);
  sceneRequested = true;
  if (!(await leaveScene())) {
    say('Stayed on the current scene.');
    return false;
  }
  const token = ++loadToken;
  showProposals([]); // they belong to the scene we are leaving
  say('Loading scene…');
  let meta;
  let labels;
  try {
    [meta, labels] = await Promise.all([api('GET', `/api/scenes/${id}`), api('GET', `/api/scenes/${id}/labels`)]);
  } catch (err) {
    if (token === loadToken) say(`Cannot load scene ${id}: ${err.message}`, 'error');
    throw err;
  }
  if (token !== loadToken) return false;

  scene = meta;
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
  if (token !== loadToken) return false;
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
    if (token === loadToken) view.setImage(img);
  } catch {
    if (token === loadToken) view.setImage(null, `${v.caption} image unavailable`);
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
    if (token === loadToken) view.setImage(img);
  } catch {
    if (token === loadToken) view.setImage(null, 'ground truth unavailable');
  }
}

async function pollGroundTruth(id, token) {
  while (token === loadToken) {
    await sleep(GT_POLL_MS);
    if (token !== loadToken) return;
    let fresh;
    try {
      fresh = await api('GET', `/api/scenes/${id}`);
    } catch {
      continue; // a hiccup: ask again next second
    }
    if (token !== loadToken) return;
    tree.update(fresh);
    scene = { ...scene, ground_truth: fresh.ground_truth };
    if (fresh.ground_truth !== 'pending') {
      await loadGroundTruth(fresh, token);
      return;
    }
  }
}

// ---------------------------------------------------------------------------------------------------------------
// Models and "predict": multigrasp proposals over the views, turned into labels by a click
// ---------------------------------------------------------------------------------------------------------------

/** The channels a scene has (older servers did not say: assume all). */
const sceneChannels = (s) => s?.channels ?? ['depth', 'ir', 'rgb'];

/** Whether `model` reads only channels the scene has (no IR image → no IR model). */
const modelFits = (model, s) => (model.channels ?? ['ir', 'depth']).every((c) => sceneChannels(s).includes(c));

/**
 * The model to use on the selected scene: the one picked in the toolbar (the server's default until then), or,
 * when the scene lacks a channel it reads (no IR image), the first loaded model that fits it.
 * @returns {string|null}
 */
function effectiveModel() {
  const wanted = models.list.find((m) => m.name === (modelChoice ?? models.default)) ?? models.list[0];
  if (!wanted) return null;
  if (!scene || modelFits(wanted, scene)) return wanted.name;
  return models.list.find((m) => modelFits(m, scene))?.name ?? null;
}

/** Fills the model selector from `GET /api/models` (loaded models only); retries while they are loading. */
async function loadModels() {
  const select = $('#model');
  try {
    const data = await api('GET', '/api/models');
    models.list = (data.models ?? []).filter((m) => m.loaded).map((m) => ({ name: m.name, channels: m.channels }));
    models.default = data.default ?? null;
    models.loaded = true;
    const failed = (data.models ?? []).filter((m) => !m.loaded);
    select.replaceChildren(
      ...models.list.map((m) => {
        const option = document.createElement('option');
        option.value = m.name;
        option.textContent = m.name;
        option.title = `reads ${(m.channels ?? []).join(' + ')}`;
        return option;
      }),
    );
    if (!models.list.length) {
      const option = document.createElement('option');
      option.textContent = 'no models';
      select.append(option);
    }
    select.title = failed.length
      ? `Not loaded: ${failed.map((m) => `${m.name} (${m.error})`).join('; ')}`
      : 'Model for Predict and the live score';
    syncModels();
    liveScore.schedule();
  } catch (err) {
    if (err.status === 503 || err.status === 0) {
      setTimeout(loadModels, err.retryAfter ? err.retryAfter * 1000 : MODELS_RETRY_MS);
      return;
    }
    select.replaceChildren(new Option('no models'));
    say(`Cannot list the models: ${err.message}`, 'error');
  }
  refresh();
}

/** Shows the model in use for the selected scene, and greys out the models it cannot feed. */
function syncModels() {
  const select = $('#model');
  for (const option of select.options) {
    const m = models.list.find((x) => x.name === option.value);
    option.disabled = !!m && !!scene && !modelFits(m, scene);
  }
  const name = effectiveModel();
  if (name) select.value = name;
  select.disabled = !models.list.length;
}

/** The toolbar's model selector changed: remember the choice and score the selection with it. */
function pickModel(name) {
  modelChoice = name;
  syncModels();
  liveScore.schedule();
  refresh();
}

/** Shows `grasps` (from multigrasp) as the proposal overlay, and its count on the page. */
function showProposals(grasps) {
  canvas.setProposals(grasps);
  const n = canvas.proposals.length;
  $('#views').dataset.proposals = String(n);
  $('#proposal-count').textContent = n ? `${n} proposal${n === 1 ? '' : 's'}` : '';
  refresh();
}

/** Runs multigrasp on the selected scene with the selected model and draws what it finds. */
async function predict() {
  if (!scene || predicting) return;
  const model = effectiveModel();
  if (!model) {
    say(models.loaded ? 'No loaded model fits this scene.' : 'The models are still loading; try again soon.', 'warn');
    return;
  }
  const token = loadToken;
  const id = scene.id;
  predicting = true;
  refresh();
  say(`Predicting grasps with ${model}…`);
  const started = performance.now();
  try {
    const data = await api('POST', `/api/scenes/${id}/multigrasp`, { model });
    if (token !== loadToken) return; // another scene meanwhile: its views are not these grasps'
    const grasps = (data.grasps ?? []).filter((g) => [g.x, g.y, g.theta, g.width_px].every(Number.isFinite));
    showProposals(grasps);
    const ms = Math.round(data.timings_ms?.total ?? performance.now() - started);
    const n = grasps.length;
    const hint = n ? ' — click one (or “Accept all”) to label it' : '';
    say(`${n} grasp${n === 1 ? '' : 's'} in ${ms} ms (${data.model ?? model})${hint}.`, n ? 'ok' : 'info');
  } catch (err) {
    if (token !== loadToken) return;
    if (err.status === 503) {
      const wait = err.retryAfter ? ` in ${err.retryAfter} s` : ' in a moment';
      say(`The server is busy (${err.message}): press Predict again${wait}.`, 'warn');
    } else {
      say(`Cannot predict: ${err.message}`, 'error');
    }
  } finally {
    predicting = false;
    refresh();
  }
}

/** Turns proposals into positive labels, each through `canvas.add` like a drawn label (undo, autosave). */
function acceptProposals(indices) {
  if (!scene) return;
  const picked = indices.map((i) => canvas.proposals[i]).filter(Boolean);
  if (!picked.length) return;
  const rest = canvas.proposals.filter((p) => !picked.includes(p));
  showProposals(rest); // first, so that the new labels are not hidden under their own proposal
  picked.forEach((g, k) => {
    // one object:added (→ one undo step) per label; the last one ends up selected
    canvas.add(new GraspRect({ ...proposalRect(g), kind: 'positive' }), { select: k === picked.length - 1 });
  });
  const n = picked.length;
  const score = Number.isFinite(picked[0].score) ? ` (score ${picked[0].score.toFixed(2)})` : '';
  say(n === 1 ? `Accepted a proposal${score} as a positive label.` : `Accepted ${n} proposals as positives.`, 'ok');
}

// ---------------------------------------------------------------------------------------------------------------
// Commands (buttons, keys)
// ---------------------------------------------------------------------------------------------------------------

/** Adds a default-sized label of `kind` in the middle of the current view, kept inside the image. */
function addLabel(kind) {
  if (!scene) return;
  const view = lastView ?? views.depth;
  const [x, y] = toImage(canvas.viewport, view.width / 2, view.height / 2);
  const clamp = (v, half, size) => (size - 1 < 2 * half ? (size - 1) / 2 : Math.min(Math.max(v, half), size - 1 - half));
  const rect = new GraspRect({
    cx: clamp(x, NEW_LABEL.w / 2, scene.width),
    cy: clamp(y, NEW_LABEL.h / 2, scene.height),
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
  if (!scene) return;
  if ((saver.dirty || saver.inFlight) && !(await saver.save())) {
    say('Save the labels first (see above), then mark the scene.', 'warn');
    return;
  }
  try {
    const fresh = await api('PUT', `/api/scenes/${scene.id}/status`, { status });
    if (scene?.id !== fresh.id) return;
    scene = { ...scene, ...fresh };
    tree.update(fresh);
    refresh();
    say(`“${fresh.name}” marked ${STATUS_TEXT[fresh.status] ?? fresh.status}.`, 'ok');
  } catch (err) {
    say(`Cannot change the status: ${err.message}`, 'error');
  }
}

async function reloadTheirs() {
  if (!scene) return;
  const version = saver.conflict?.version;
  const ok = window.confirm(
    `Discard your unsaved changes to “${scene.name}” and load the labels saved elsewhere` +
      `${version == null ? '' : ` (version ${version})`}?`,
  );
  if (!ok) return;
  const id = scene.id;
  try {
    const data = await api('GET', `/api/scenes/${id}/labels`);
    if (scene?.id !== id) return;
    showLabels(data);
    say(`Loaded their labels: version ${data.version}.`, 'ok');
  } catch (err) {
    say(`Cannot reload the labels: ${err.message}`, 'error');
  }
}

async function save() {
  if (!scene) return;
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

function toggleHelp(show = $('#shortcuts').hidden) {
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

function run(action) {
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

function onKeyDown(e) {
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

// ---------------------------------------------------------------------------------------------------------------
// Start-up
// ---------------------------------------------------------------------------------------------------------------

function setupViews() {
  for (const { name } of VIEWS) {
    const el = document.querySelector(`canvas[data-view="${name}"]`);
    const view = canvas.attach(el, name);
    views[name] = view;
    new ResizeObserver(() => {
      if (view.resize() && !canvas.viewportTouched && scene) fitViews();
    }).observe(el);
    el.addEventListener('pointermove', (e) => {
      lastView = view;
      const r = el.getBoundingClientRect();
      const [x, y] = toImage(canvas.viewport, e.clientX - r.left, e.clientY - r.top);
      $('#cursor-pos').textContent = scene ? `x ${Math.round(x)}  y ${Math.round(y)}` : '';
    });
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

function setupPage() {
  document.addEventListener('click', (e) => {
    const el = e.target.closest('[data-action]');
    if (el && !el.disabled) {
      e.preventDefault();
      run(el.dataset.action);
    }
  });
  $('#shortcuts').addEventListener('click', (e) => e.target.id === 'shortcuts' && toggleHelp(false));
  document.addEventListener('keydown', onKeyDown);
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
  if (sceneRequested) return;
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
  scene: () => (scene ? { id: scene.id, width: scene.width, height: scene.height } : null),
  selectScene: (id) => selectScene(id),
  version: () => saver.version,
  selected: () => canvas.selectedIndex,
  proposals: () => canvas.proposals.map((p) => ({ ...p })),
  model: () => effectiveModel(),
  viewToClient: (view, x, y) => {
    if (!views[view]) throw new Error(`no view "${view}" (ir, depth, rgb, gt)`);
    return views[view].imageToClient(x, y);
  },
};

start();
