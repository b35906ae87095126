// Form controls several pages share: pickers for profiles, cycles, benches, bench parameters
// and controllers.

import { h } from "./dom.js";

// What the server offers (``/api/meta``: its built-in bench parameter sets, controller laws,
// criteria metrics and operators), learnt before the first page renders (``store.meta``).
export const BUILTIN_BENCHES = [];
export const CONTROLLERS = [];
export const METRICS = [];
export const OPS = [];

/** Fill the lists above from an ``/api/meta`` answer. */
export function learnChoices(meta) {
  BUILTIN_BENCHES.splice(0, Infinity, ...Object.keys(meta.bench_parameters).sort());
  CONTROLLERS.splice(0, Infinity, ...meta.controllers);
  METRICS.splice(0, Infinity, ...meta.metrics);
  OPS.splice(0, Infinity, ...meta.criteria_ops);
}

export function select(options, value, attrs = {}) {
  return h(
    "select",
    attrs,
    options.map((o) => {
      const [v, label] = Array.isArray(o) ? o : [o, o];
      return h("option", { value: v, selected: String(v) === String(value) }, label);
    }),
  );
}

/** A bench-parameters picker: a built-in name, or JSON ({"base": "combined", ...}).
 * ``.value()`` returns the string or object for the API; throws for bad JSON. */
export function benchParameters(value, { disabled = false } = {}) {
  const custom = value !== undefined && typeof value !== "string";
  const choice = select([...BUILTIN_BENCHES, ["custom", "custom (JSON)…"]], custom ? "custom" : value || "combined", {
    disabled,
  });
  const text = h("textarea", {
    readonly: disabled,
    rows: 4,
    "aria-label": "Bench parameters as JSON",
    placeholder: '{"base": "combined", "nonideal": {"torque_noise_nm": 0}}',
    hidden: !custom,
    value: custom ? JSON.stringify(value, null, 1) : "",
  });
  choice.addEventListener("change", () => {
    text.hidden = choice.value !== "custom";
    if (!text.hidden && !text.value) text.value = '{"base": "combined"}';
  });
  const wrap = h("div", { class: "bench-parameters" }, choice, text);
  wrap.control = choice;
  wrap.value = () => {
    if (choice.value !== "custom") return choice.value;
    try {
      return JSON.parse(text.value);
    } catch (err) {
      throw new Error(`bench parameters: not valid JSON (${err.message})`);
    }
  };
  return wrap;
}

/** A terrain picker's options from ``/api/terrains``: each terrain's name, and whether it
 * has soil (a soft terrain needs the profile's ``tracks`` section). */
export function terrainOptions(terrains) {
  return terrains.map((t) => [t.name, t.soft ? `${t.name}${t.builtin ? "" : " (uploaded)"}` : `${t.name} (no soil)`]);
}

/** A terrain picker (``name="terrain"``); ``hard`` unless ``value`` names another. */
export function terrainSelect(terrains, value, attrs = {}) {
  const known = terrains.some((t) => t.name === value);
  const options = terrainOptions(terrains);
  if (value && !known) options.push([value, `${value} (no longer uploaded)`]);
  const el = select(options, value || "hard", { name: "terrain", "data-testid": "terrain-choice", ...attrs });
  el.title = "Ground under the tracks: hard (no soil) or a soft soil (Bekker / Janosi-Hanamoto)";
  return el;
}

export function nameOptions(rows) {
  return rows.map((r) => [r.name, r.name]);
}
