/**
 * The state the annotator's modules share: the one `GraspCanvas` (labels, selection, viewport) and its four
 * views, the undo stack, and `page`, what is selected or in flight. Several modules write `page`, so it is one
 * object rather than exported `let`s (an importer cannot assign those).
 */
import { GraspCanvas, History } from './editor.js';

/** The four views, in page order. `channel` is the SCENE.channels entry the image needs (none for gt). */
export const VIEWS = [
  { name: 'ir', caption: 'IR', channel: 'ir', file: 'ir.png' },
  { name: 'depth', caption: 'Depth', channel: 'depth', file: 'depth.png' },
  { name: 'rgb', caption: 'RGB', channel: 'rgb', file: 'rgb.png' },
  { name: 'gt', caption: 'Ground truth', channel: null, file: 'gt.png' },
];

export const canvas = new GraspCanvas();
export const undoStack = new History();
/** @type {Record<string, import('./editor.js').CanvasView>} */
export const views = {};

export const page = {
  /** The selected scene (SCENE from the API), or null. */
  scene: null,
  /** Bumped on every scene load so that late answers for an earlier scene are dropped. */
  loadToken: 0,
  /** True once anything (a click, a test hook, the URL) asked for a scene: the start-up default then stays out. */
  sceneRequested: false,
  /** The view the pointer was last over: "the current view" for new labels. */
  lastView: null,
  /** True while a multigrasp request is in flight (one at a time). */
  predicting: false,
  /** The scene whose first edit already asked to mark it "in progress". */
  statusAsked: null,
};

/** What runs when the page state changed: `annotator-scene.js` registers its `refresh` here, so that the
 * modules it imports can ask for a refresh without importing it back. */
const onChange = [];

/** Registers `f` to run on every `changed()`. */
export function whenChanged(f) {
  onChange.push(f);
}

/** Tells the page its state changed (buttons, save state, title follow). */
export function changed() {
  for (const f of onChange) f();
}
