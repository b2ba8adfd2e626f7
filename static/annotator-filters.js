/** Per-view brightness and contrast sliders, remembered across scenes and reloads (localStorage). */

const FILTER_KEY = 'grasplab.view-filters';
/** Sliders run from -100 to 100 on a log scale, neutral in the middle: ±100 is ×4 or ÷4. */
const SLIDER_STEPS_PER_DOUBLING = 50;

function loadFilters() {
  try {
    return JSON.parse(localStorage.getItem(FILTER_KEY)) ?? {};
  } catch {
    return {}; // storage blocked or garbage: start neutral
  }
}

function saveFilters(filters) {
  try {
    localStorage.setItem(FILTER_KEY, JSON.stringify(filters));
  } catch {
    // not remembering slider positions is harmless
  }
}

/** Wires the sliders in each view's caption (`[data-view-box]`) to the image filter of `views[name]`. */
export function setupFilters(views) {
  const filters = loadFilters();
  for (const name of Object.keys(views)) {
    const box = document.querySelector(`[data-view-box="${name}"]`);
    const sliders = box.querySelectorAll('input[data-filter]');
    const current = { brightness: 1, contrast: 1, ...filters[name] };
    const apply = () => {
      views[name].setFilter(current);
      filters[name] = { ...current };
      saveFilters(filters);
    };
    for (const slider of sliders) {
      const key = slider.dataset.filter;
      slider.value = String(Math.round(Math.log2(current[key]) * SLIDER_STEPS_PER_DOUBLING));
      slider.addEventListener('input', () => {
        current[key] = 2 ** (Number(slider.value) / SLIDER_STEPS_PER_DOUBLING);
        apply();
      });
      // Double-click puts a slider back to neutral.
      slider.addEventListener('dblclick', () => {
        slider.value = '0';
        current[key] = 1;
        apply();
      });
    }
    apply();
  }
}
