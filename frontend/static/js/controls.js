// Form controls several pages share: pickers for profiles, cycles, benches, bench parameters
// and controllers.

import { h } from "./dom.js";

// The server has no endpoint listing these (see the report): kept in step with
// controller/data/builtin/benches/*.json and controller/control/records.py LAWS.
export const BUILTIN_BENCHES = ["combined", "paper"];
export const CONTROLLERS = ["speed-tracking", "speed-tracking-paper", "imd"];
// server/criteria.py KNOWN_METRICS
export const METRICS = [
  ...["raw", "filtered"].flatMap((k) => ["within_2pct", "within_5pct", "mean_pct", "rms_pct", "max_abs_pct"].map((m) => `mu.${k}.${m}`)),
  ...["left", "right"].flatMap((s) => ["rms_kmh", "max_abs_kmh", "lag_ms"].map((m) => `tracking.${s}.${m}`)),
  "windows.max_abs_error_pct",
  ...["drive_l_kwh", "drive_r_kwh", "regen_l_kwh", "regen_r_kwh"].map((m) => `energy_kwh.${m}`),
  "duration_s",
];
export const OPS = [">=", "<=", ">", "<"];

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

export function nameOptions(rows) {
  return rows.map((r) => [r.name, r.name]);
}
