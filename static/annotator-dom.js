/** Small DOM helpers shared by the annotator's modules: `$` and the status bar's `say`. */

export const $ = (selector, root = document) => root.querySelector(selector);

/** Shows a message in the status bar; `level` is info, ok, warn or error. */
export function say(text, level = 'info') {
  const el = $('#status-text');
  el.textContent = text;
  el.dataset.level = level;
}
