/**
 * The scene tree on the left: folders (with "3/12 done") and scenes, each item with the scene's status and label
 * count. One item is a Tab stop at a time (the selected one); ↑/↓/Home/End move through the list, Enter or
 * Space opens a scene, ←/→ fold and unfold its folder.
 */
import { folderProgress, sceneOrder } from './annotator-logic.js';

/** How a scene's status reads on the page. */
export const STATUS_TEXT = { unlabeled: 'unlabeled', in_progress: 'in progress', done: 'done' };

/** Folders and scenes on the left; each item shows the scene's status and label count. */
export class SceneTree {
  /**
   * @param {HTMLElement} el
   * @param {(id:number) => void} onSelect
   */
  constructor(el, onSelect) {
    this.el = el;
    /** @type {Map<number, object>} */
    this.scenes = new Map();
    /** @type {{name:string, scenes:object[]}[]} */
    this.folders = [];
    this.selectedId = null;
    const pick = (e) => {
      const item = e.target.closest('[data-scene-id]');
      if (item) onSelect(Number(item.dataset.sceneId));
    };
    el.addEventListener('click', pick);
    el.addEventListener('keydown', (e) => {
      const item = e.target.closest('[data-scene-id]');
      if (!item) return;
      if (e.key === 'Enter' || e.key === ' ') {
        e.preventDefault();
        pick(e);
        return;
      }
      const moves = { ArrowDown: 1, ArrowUp: -1, Home: -Infinity, End: Infinity };
      if (e.key in moves) {
        e.preventDefault(); // the page's arrows nudge labels; here they walk the list
        this.#focusStep(item, moves[e.key]);
      } else if (e.key === 'ArrowLeft' || e.key === 'ArrowRight') {
        e.preventDefault();
        item.closest('details').open = e.key === 'ArrowRight';
        if (e.key === 'ArrowLeft') item.closest('details').querySelector('summary').focus();
      }
    });
  }

  has(id) {
    return this.scenes.has(id);
  }

  /** Scene ids in tree order. */
  order() {
    return sceneOrder(this.folders);
  }

  /** Rebuilds the tree from `GET /api/scenes`. */
  render(folders) {
    this.scenes.clear();
    this.folders = folders.map((f) => ({ name: f.name, scenes: [...f.scenes] }));
    this.el.replaceChildren();
    if (!folders.length) {
      const empty = document.createElement('p');
      empty.className = 'tree-empty';
      empty.textContent = 'No scenes yet.';
      this.el.append(empty);
      return;
    }
    for (const folder of this.folders) {
      const details = document.createElement('details');
      details.className = 'folder';
      details.open = true;
      const summary = document.createElement('summary');
      summary.tabIndex = -1; // reachable by ← from an item; Tab goes to the selected scene only
      const name = document.createElement('span');
      name.textContent = folder.name || '(no folder)';
      const count = document.createElement('span');
      count.className = 'folder-count';
      summary.append(name, count);
      const list = document.createElement('ul');
      list.setAttribute('role', 'group');
      for (const scene of folder.scenes) {
        const item = document.createElement('li');
        item.className = 'scene';
        item.tabIndex = -1;
        item.setAttribute('role', 'treeitem');
        item.dataset.sceneId = String(scene.id);
        list.append(item);
        this.scenes.set(scene.id, scene);
        this.#fill(item, scene);
      }
      details.append(summary, list);
      this.el.append(details);
      this.#count(folder, count);
    }
    this.select(this.selectedId);
  }

  /** Refreshes one scene's item (status, label count, ground truth) and its folder's progress. */
  update(scene) {
    if (!this.scenes.has(scene.id)) return;
    this.scenes.set(scene.id, scene);
    for (const folder of this.folders) {
      const i = folder.scenes.findIndex((s) => s.id === scene.id);
      if (i >= 0) folder.scenes[i] = scene;
    }
    const item = this.#item(scene.id);
    if (!item) return;
    this.#fill(item, scene);
    const folder = this.folders.find((f) => f.scenes.some((s) => s.id === scene.id));
    this.#count(folder, item.closest('details').querySelector('.folder-count'));
  }

  /** Highlights the selected scene; it becomes the tree's one Tab stop. */
  select(id) {
    this.selectedId = id;
    const items = [...this.el.querySelectorAll('[data-scene-id]')];
    for (const item of items) {
      const on = Number(item.dataset.sceneId) === id;
      item.classList.toggle('selected', on);
      item.setAttribute('aria-selected', String(on));
      item.tabIndex = on ? 0 : -1;
      if (on) item.scrollIntoView({ block: 'nearest' });
    }
    if (items.length && !items.some((i) => i.tabIndex === 0)) items[0].tabIndex = 0;
  }

  #focusStep(item, step) {
    // Items of folded folders are skipped: they are not on screen.
    const items = [...this.el.querySelectorAll('[data-scene-id]')].filter((i) => i.closest('details').open);
    const at = items.indexOf(item);
    const target = Number.isFinite(step) ? at + step : step > 0 ? items.length - 1 : 0;
    const to = items[Math.min(items.length - 1, Math.max(0, target))];
    if (!to) return;
    for (const i of items) i.tabIndex = i === to ? 0 : -1;
    to.focus();
    to.scrollIntoView({ block: 'nearest' });
  }

  #count(folder, el) {
    if (!folder || !el) return;
    const p = folderProgress(folder.scenes);
    el.textContent = p.text;
    el.dataset.complete = String(p.total > 0 && p.done === p.total);
    el.title = `${p.done} of ${p.total} scenes done`;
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
