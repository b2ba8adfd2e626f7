/** The scene tree on the left: folders and scenes, each item with the scene's status and label count. */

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
