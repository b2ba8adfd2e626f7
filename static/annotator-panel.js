/** The info panel under the views: type the selected rectangle's centre, size and angle. */
import { MIN_SIZE, graspAxis } from './editor.js';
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
      angle: form.elements.namedItem('angle'),
    };
    form.addEventListener('submit', (e) => e.preventDefault());
    form.addEventListener('change', (e) => this.apply(e.target));
    form.addEventListener('keydown', (e) => {
      if (e.key === 'Enter' && e.target.name in this.fields) {
        e.preventDefault();
        this.apply(e.target);
        e.target.select?.();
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
      $('#info-grasp').textContent = '';
      return;
    }
    this.fields.kind.value = rect.kind;
    this.fields.cx.value = fmt(rect.cx);
    this.fields.cy.value = fmt(rect.cy);
    this.fields.w.value = fmt(rect.w);
    this.fields.h.value = fmt(rect.h);
    this.fields.angle.value = fmt((rect.angle * 180) / Math.PI);
    $('#info-grasp').textContent = rect.kind === 'positive' ? `grasp θ ${fmt((graspAxis(rect).theta * 180) / Math.PI)}°` : '';
  }

  /** Applies one field; an unreadable number puts the current value back. */
  apply(input) {
    const rect = this.canvas.selected;
    const key = input?.name;
    if (!rect || !(key in this.fields)) return;
    if (key === 'kind') {
      this.canvas.modify(rect, { kind: input.value }, 'info');
      return;
    }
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
      angle: { angle: (value * Math.PI) / 180 },
    }[key];
    if (!this.canvas.modify(rect, props, 'info')) this.show();
  }
}
