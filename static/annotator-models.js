/**
 * Which of the server's models can read which scene, and so which one the annotator uses. Pure (no DOM, no
 * requests) so that node's test runner checks it: static/tests/models.test.mjs.
 */

/** The channels a scene has (older servers did not say: assume all). */
export const sceneChannels = (s) => s?.channels ?? ['depth', 'ir', 'rgb'];

/** Whether `model` reads only channels the scene has (no IR image → no IR model). */
export const modelFits = (model, s) => (model.channels ?? ['ir', 'depth']).every((c) => sceneChannels(s).includes(c));

/**
 * The model to use on `scene`: the one named `wanted` (the first of `list` when none is), or, when the scene
 * lacks a channel it reads (no IR image), the first model of `list` that fits it.
 * @param {{name: string, channels?: string[]}[]} list the loaded models
 * @param {string|null} wanted the toolbar's pick, else the server's default
 * @param {object|null} scene SCENE from the API; null: none selected, any model will do
 * @returns {string|null}
 */
export function chooseModel(list, wanted, scene) {
  const model = list.find((m) => m.name === wanted) ?? list[0];
  if (!model) return null;
  if (!scene || modelFits(model, scene)) return model.name;
  return list.find((m) => modelFits(m, scene))?.name ?? null;
}
