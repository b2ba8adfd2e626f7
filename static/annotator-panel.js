/**
 * The info panel under the views: type the selected rectangle's centre, size and grasp θ. θ is the grasp
 * orientation of SPEC §2/§4 (the closing axis, perpendicular to the longest edge) in [0°, 180°), the one angle
 * the page shows; the rotation badge shows the same number.
 */
import { MIN_SIZE, angleForGraspTheta, clampCenter, graspAxis } from './editor.js';
import { $ } from './annotator-dom.js';

/** Shows the selection's geometry and applies typed values as one undoable edit each. */
export class InfoPanel {
  /**
   * @param {HTMLFormElement} form
   * @param {import('./editor.js').GraspCanvas} canvas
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
      theta: form.elements.namedItem('theta'),
    };
    /** What `show` last wrote into each field: a field still showing it has not been edited (its rounding is not an
     * edit, so leaving a field, Enter's blur included, never moves a label by the rounding). */
    this.shown = {};
    form.addEventListener('submit', (e) => e.preventDefault());
    form.addEventListener('change', (e) => this.apply(e.target));
    form.addEventListener('keydown', (e) => {
      if (e.key === 'Enter' && e.target.name in this.fields) {
        // Enter commits and hands the keys back to the views: Ctrl+Z then undoes this edit, not the field's text.
        e.preventDefault();
        e.stopPropagation();
        this.apply(e.target);
        e.target.blur();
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
      return;
    }
    this.fields.kind.value = rect.kind;
    this.shown = {
      cx: fmt(rect.cx),
      cy: fmt(rect.cy),
      w: fmt(rect.w),
      h: fmt(rect.h),
      // Rounded to 0.1° and kept under 180 (179.96° would round up to 180).
      theta: fmt(Math.min(179.9, (graspAxis(rect).theta * 180) / Math.PI)),
    };
    for (const [key, text] of Object.entries(this.shown)) this.fields[key].value = text;
  }

  /** Applies one field; an unreadable number puts the current value back. The label stays inside the image. */
  apply(input) {
    const rect = this.canvas.selected;
    const key = input?.name;
    if (!rect || !(key in this.fields)) return;
    if (key === 'kind') {
      this.canvas.modify(rect, { kind: input.value }, 'info');
      return;
    }
    if (input.value === this.shown[key]) return;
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
      theta: { angle: angleForGraspTheta(rect, (value * Math.PI) / 180) },
    }[key];
    const next = { ...rect.toJSON(), ...props };
    const inside = clampCenter(next, this.canvas.imageWidth, this.canvas.imageHeight);
    if (!this.canvas.modify(rect, { ...props, ...inside }, 'info')) this.show();
  }
}
