/**
 * Saving the labels: one PUT at a time with the version last held; autosave; a conflict (409) is the
 * annotator's decision, never overwritten on its own.
 */
import { api } from './annotator-api.js';

/** Autosave this long after the last modification. */
const AUTOSAVE_MS = 1500;
/** After a network or server error, try again after this long. */
const RETRY_MS = 5000;

/**
 * Tracks unsaved edits by revision numbers (edits made while a PUT is in flight stay unsaved) and saves them.
 * It never overwrites another save on its own: a 409 stops autosave until the annotator picks "Keep mine"
 * (re-PUT with the server's version) or "Reload theirs" (the caller resets it after loading theirs).
 */
export class Saver {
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
