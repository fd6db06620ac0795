// The switches for comparisons (benchmarks/bench_web.py), kept away from normal use.
//
// They are read from `window.imagetalkDebug` each time they are needed, so a script may set them at any time:
//   window.imagetalkDebug = { whole: true, prepare: false }
// * whole: one part holding the whole sentence (the path before streaming); default false;
// * prepare: have the first part made while the text is typed, and let Speak use it; default true.
// Without that object the page behaves as it does for everyone. With `?debug=1` in the page's address the
// page creates the object itself and shows the two switches as checkboxes under the controls.

const DEFAULTS = { whole: false, prepare: true };

export function switches() {
  const given = window.imagetalkDebug;
  if (!given || typeof given !== "object") return { ...DEFAULTS };
  return { whole: given.whole === true, prepare: given.prepare !== false };
}

export const debugRequested = () => new URLSearchParams(window.location.search).get("debug") === "1";

// The checkboxes: `window.imagetalkDebug`'s two properties stand for them (setting one ticks its box).
export function showDebugSwitches(parent) {
  const fieldset = document.createElement("fieldset");
  fieldset.id = "debug";
  const legend = document.createElement("legend");
  legend.textContent = "Debug: comparisons (benchmarks/bench_web.py)";
  fieldset.append(legend);
  const boxes = {};
  for (const [name, text] of [["whole", "whole sentence first"], ["prepare", "make the first part while typing"]]) {
    const label = document.createElement("label"), box = document.createElement("input");
    box.type = "checkbox"; box.id = `debug-${name}`; box.checked = DEFAULTS[name];
    label.append(box, ` ${name}: ${text}`);
    fieldset.append(label);
    boxes[name] = box;
  }
  parent.append(fieldset);
  const flags = {};
  for (const name of Object.keys(boxes)) {
    Object.defineProperty(flags, name, {
      enumerable: true, get: () => boxes[name].checked, set: (value) => { boxes[name].checked = Boolean(value); } });
  }
  window.imagetalkDebug = flags;
}
