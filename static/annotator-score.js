/** The live score: what the model thinks of the selected label's grasp (its centre, its grasp orientation). */
import { graspAxis } from './editor.js';
import { ApiError, api } from './annotator-api.js';
import { scoreText } from './annotator-logic.js';

/** Score the selected label this long after it last changed (a burst of nudges costs one request). */
const SCORE_DEBOUNCE_MS = 150;
/** An error in place of the live score stays this long. */
const SCORE_ERROR_MS = 4000;

/**
 * Scores the selected label on the server a moment after it is selected or edited, into `#info-score`. Only the
 * newest request counts: each change bumps a token, and an answer for an older token (an earlier edit, another
 * label, another scene or model) is dropped. Failures show briefly in place of the score; nothing throws.
 */
export class LiveScore {
  /**
   * @param {HTMLElement} el
   * @param {import('./editor.js').GraspCanvas} canvas
   * @param {() => {sceneId: number|undefined, model: string|null, modelsLoaded: boolean}} target what to score
   *   on: the selected scene (undefined: none), the model in use for it, and whether the model list has come
   */
  constructor(el, canvas, target) {
    this.el = el;
    this.canvas = canvas;
    this.target = target;
    this.token = 0;
    this.timer = 0;
    this.errorTimer = 0;
  }

  /** The selection changed or was edited: forget what is shown and score it again shortly. */
  schedule() {
    const token = this.#bump();
    if (!this.canvas.selected || this.target().sceneId === undefined) {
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
    const { sceneId, model, modelsLoaded } = this.target();
    if (!rect || sceneId === undefined) return;
    if (!model) {
      this.#show(modelsLoaded ? 'model: none fits this scene' : 'model: not loaded yet', 'error');
      return;
    }
    const pose = { x: rect.cx, y: rect.cy, theta: graspAxis(rect).theta };
    try {
      const data = await api('POST', `/api/scenes/${sceneId}/classify`, { poses: [pose], model });
      if (token !== this.token) return;
      const score = data?.scores?.[0]?.score;
      if (!Number.isFinite(score)) throw new ApiError(200, { detail: 'no score in the answer' });
      this.#show(`model: ${scoreText(score)} (${data.model ?? model})`, 'ok');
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
