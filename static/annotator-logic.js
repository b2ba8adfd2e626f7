/**
 * The annotator page's pure rules, apart from the editor's geometry: what a failed save says, the order scenes
 * come in (next/previous), a folder's progress, proposal scores as text, and the ground-truth overlay's colour.
 * No DOM and no requests, so that node's test runner checks them: static/tests/logic.test.mjs.
 */

/** The ground-truth overlay's graspable pixels are pure green (src/imaging.rs `overlay`); the page shows them in
 * amber, apart from the positive labels' green and the proposals' magenta → cyan. */
export const GT_COLOR = Object.freeze([255, 176, 0]);

/**
 * Repaints an RGBA pixel buffer's pure-green pixels (the overlay's graspable ones) in `rgb`, in place.
 * @param {Uint8ClampedArray|number[]} data RGBA bytes, as `ImageData.data`
 * @param {[number, number, number]} [rgb]
 * @returns {number} how many pixels were repainted
 */
export function recolorGraspable(data, rgb = GT_COLOR) {
  let n = 0;
  for (let i = 0; i + 3 < data.length; i += 4) {
    if (data[i] === 0 && data[i + 1] === 255 && data[i + 2] === 0) {
      data[i] = rgb[0];
      data[i + 1] = rgb[1];
      data[i + 2] = rgb[2];
      n++;
    }
  }
  return n;
}

/**
 * A refused save (422 naming `label_index`) as one plain sentence in the page's own numbering: the info panel's
 * "#N" (1-based). The server's detail starts with its own 0-based "label i: ", which is dropped.
 * @param {number} index the 0-based label index the server names
 * @param {string} detail the problem's detail
 * @returns {string}
 */
export function saveErrorText(index, detail) {
  const why = String(detail ?? '').replace(/^label \d+:\s*/, '').replace(/[.\s]+$/, '') || 'it is not a valid label';
  return `Not saved: label #${index + 1} (now selected) is refused because ${why}.`;
}

/**
 * Scene ids in the order the tree shows them: folder by folder, as `GET /api/scenes` lists them.
 * @param {{scenes: {id:number}[]}[]} folders
 * @returns {number[]}
 */
export function sceneOrder(folders) {
  return folders.flatMap((f) => f.scenes.map((s) => s.id));
}

/**
 * The scene `step` places after `id` in `order` (-1: before), or null past either end (no wrap-around: the end
 * of the list is news worth stopping at). With `id` not in the list, the first (or last) scene.
 * @returns {number|null}
 */
export function neighbourScene(order, id, step) {
  const i = order.indexOf(id);
  if (i < 0) return order.length ? order[step > 0 ? 0 : order.length - 1] : null;
  return order[i + step] ?? null;
}

/**
 * The next scene after `id` that is not done (for Done-and-next), else null.
 * @param {number[]} order
 * @param {Map<number, {status?:string}>} scenes
 */
export function nextOpenScene(order, scenes, id) {
  const i = order.indexOf(id);
  for (let k = i + 1; k < order.length; k++) if (scenes.get(order[k])?.status !== 'done') return order[k];
  return null;
}

/**
 * A folder header's progress: `{done, total, text: "3/12 done"}`.
 * @param {{status?:string}[]} scenes
 */
export function folderProgress(scenes) {
  const done = scenes.filter((s) => s.status === 'done').length;
  return { done, total: scenes.length, text: `${done}/${scenes.length} done` };
}

/**
 * A model score as the page shows it everywhere (proposal hover, accept message, live score): two decimals.
 * @param {number} score
 * @returns {string}
 */
export function scoreText(score) {
  return Number.isFinite(score) ? score.toFixed(2) : '–';
}
