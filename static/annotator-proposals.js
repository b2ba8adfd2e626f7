/**
 * The server's models and "predict": the toolbar's model selector, the live score of the selected label, and
 * multigrasp proposals drawn over the views and turned into labels by a click. A proposal's score is the one
 * `/classify` gives its pose (the server's default method scores that way), so the score a hover shows is the
 * live score the label gets once accepted; proposals a label already covers are left out.
 */
import { GraspRect, proposalRect, uncoveredProposals } from './editor.js';
import { scoreText } from './annotator-logic.js';
import { api } from './annotator-api.js';
import { $, say } from './annotator-dom.js';
import { chooseModel, modelFits } from './annotator-models.js';
import { LiveScore } from './annotator-score.js';
import { canvas, changed, page } from './annotator-state.js';

/** While the server's models are still loading, ask for the list again after this long (unless told). */
const MODELS_RETRY_MS = 2000;

/** The server's loaded models `{name, channels}` and its default; `loaded` once the list has come. */
const models = { loaded: false, default: null, list: [] };
/** The model picked in the toolbar, or null for the server's default. */
let modelChoice = null;

export const liveScore = new LiveScore($('#info-score'), canvas, () => ({
  sceneId: page.scene?.id,
  model: effectiveModel(),
  modelsLoaded: models.loaded,
}));

/**
 * The model to use on the selected scene: the one picked in the toolbar (the server's default until then), or,
 * when the scene lacks a channel it reads (no IR image), the first loaded model that fits it.
 * @returns {string|null}
 */
export function effectiveModel() {
  return chooseModel(models.list, modelChoice ?? models.default, page.scene);
}

/** Fills the model selector from `GET /api/models` (loaded models only); retries while they are loading. */
export async function loadModels() {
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
  changed();
}

/** Shows the model in use for the selected scene, and greys out the models it cannot feed. */
export function syncModels() {
  const select = $('#model');
  for (const option of select.options) {
    const m = models.list.find((x) => x.name === option.value);
    option.disabled = !!m && !!page.scene && !modelFits(m, page.scene);
  }
  const name = effectiveModel();
  if (name) select.value = name;
  select.disabled = !models.list.length;
}

/** The toolbar's model selector changed: remember the choice and score the selection with it. */
export function pickModel(name) {
  modelChoice = name;
  syncModels();
  liveScore.schedule();
  changed();
}

/** Shows `grasps` (from multigrasp) as the proposal overlay, and its count on the page. */
export function showProposals(grasps) {
  canvas.setProposals(grasps);
  const n = canvas.proposals.length;
  $('#views').dataset.proposals = String(n);
  $('#proposal-count').textContent = n ? `${n} proposal${n === 1 ? '' : 's'}` : '';
  changed();
}

/** Runs multigrasp on the selected scene with the selected model and draws what it finds. */
export async function predict() {
  if (!page.scene || page.predicting) return;
  const model = effectiveModel();
  if (!model) {
    say(models.loaded ? 'No loaded model fits this scene.' : 'The models are still loading; try again soon.', 'warn');
    return;
  }
  const token = page.loadToken;
  const id = page.scene.id;
  page.predicting = true;
  changed();
  say(`Predicting grasps with ${model}…`);
  const started = performance.now();
  try {
    const data = await api('POST', `/api/scenes/${id}/multigrasp`, { model });
    if (token !== page.loadToken) return; // another scene meanwhile: its views are not these grasps'
    const found = (data.grasps ?? []).filter((g) => [g.x, g.y, g.theta, g.width_px].every(Number.isFinite));
    const grasps = uncoveredProposals(found, canvas.objects);
    showProposals(grasps);
    const ms = Math.round(data.timings_ms?.total ?? performance.now() - started);
    const n = grasps.length;
    const covered = found.length - n;
    const left = covered ? `, ${covered} already labelled left out` : '';
    const hint = n ? ' — hover one for its score, click it (or “Accept all”) to label it' : '';
    say(`${n} grasp${n === 1 ? '' : 's'} in ${ms} ms (${data.model ?? model})${left}${hint}.`, n ? 'ok' : 'info');
  } catch (err) {
    if (token !== page.loadToken) return;
    if (err.status === 503) {
      const wait = err.retryAfter ? ` in ${err.retryAfter} s` : ' in a moment';
      say(`The server is busy (${err.message}): press Predict again${wait}.`, 'warn');
    } else {
      say(`Cannot predict: ${err.message}`, 'error');
    }
  } finally {
    page.predicting = false;
    changed();
  }
}

/**
 * Turns proposals into positive labels in one `canvas.addAll`: one `object:added`, so one undo step and one
 * autosave however many there are ("Accept all" is undone by one Ctrl+Z). The last one ends up selected.
 */
export function acceptProposals(indices) {
  if (!page.scene) return;
  const picked = indices.map((i) => canvas.proposals[i]).filter(Boolean);
  if (!picked.length) return;
  const rest = canvas.proposals.filter((p) => !picked.includes(p));
  showProposals(rest); // first, so that the new labels are not hidden under their own proposal
  canvas.addAll(picked.map((g) => new GraspRect({ ...proposalRect(g), kind: 'positive' })));
  const n = picked.length;
  const score = Number.isFinite(picked[0].score) ? ` (score ${scoreText(picked[0].score)})` : '';
  const one = `Accepted a proposal${score} as a positive label.`;
  say(n === 1 ? one : `Accepted ${n} proposals as positives (one undo step).`, 'ok');
}

/** The hover text of a proposal: its score, as the live score will read once it is a label. */
export function proposalTip(p) {
  return `score ${scoreText(p.score)} — click to accept`;
}
