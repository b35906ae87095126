// Small DOM helpers and number/time formatting shared by every page.

/** Create an element: h("a", {href: "/", class: "x", onclick: fn}, "text", child, [more]). */
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value === null || value === undefined || value === false) continue;
    if (key === "class") el.className = value;
    else if (key === "text") el.textContent = value;
    else if (key === "dataset") Object.assign(el.dataset, value);
    else if (key.startsWith("on") && typeof value === "function") {
      el.addEventListener(key.slice(2), value);
    } else if (key === "value" && "value" in el) el.value = value;
    else if (key === "checked" || key === "selected" || key === "disabled" || key === "hidden") {
      el[key] = Boolean(value);
    } else el.setAttribute(key, value === true ? "" : String(value));
  }
  append(el, children);
  return el;
}

function append(el, children) {
  for (const child of children) {
    if (child === null || child === undefined || child === false) continue;
    if (Array.isArray(child)) append(el, child);
    else if (child instanceof Node) el.appendChild(child);
    else el.appendChild(document.createTextNode(String(child)));
  }
}

/** Replace the children of ``el``. */
export function mount(el, ...children) {
  el.replaceChildren();
  append(el, children);
  return el;
}

export function num(value, digits = 2) {
  if (value === null || value === undefined || Number.isNaN(value)) return "—";
  if (!Number.isFinite(value)) return String(value);
  return Number(value).toLocaleString("en-US", {
    minimumFractionDigits: digits,
    maximumFractionDigits: digits,
  });
}

/** A share 0..1 as a percentage. */
export function share(value, digits = 1) {
  if (value === null || value === undefined) return "—";
  return `${num(value * 100, digits)} %`;
}

export function when(iso) {
  if (!iso) return "—";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  return d.toLocaleString("en-GB", {
    year: "numeric",
    month: "2-digit",
    day: "2-digit",
    hour: "2-digit",
    minute: "2-digit",
    second: "2-digit",
  });
}

/** Seconds as "1 h 02 min", "3 min 04 s" or "12.3 s". */
export function duration(seconds) {
  if (seconds === null || seconds === undefined || !Number.isFinite(seconds)) return "—";
  const s = Math.max(0, seconds);
  if (s < 60) return `${s.toFixed(s < 10 ? 1 : 0)} s`;
  const m = Math.floor(s / 60);
  if (m < 60) return `${m} min ${String(Math.floor(s % 60)).padStart(2, "0")} s`;
  return `${Math.floor(m / 60)} h ${String(m % 60).padStart(2, "0")} min`;
}

export function ago(iso) {
  if (!iso) return "never";
  const s = (Date.now() - new Date(iso).getTime()) / 1000;
  if (!Number.isFinite(s)) return iso;
  return s < 2 ? "just now" : `${duration(s)} ago`;
}

/** States of a run still going: the server's ``active_run_states`` (``/api/meta``), learnt
 * before the first page renders (``store.meta``). */
export const ACTIVE = new Set();

/** "aborted (e-stop)", "running (stopping)", "completed". */
export function stateText(run) {
  const state = run.state;
  if (ACTIVE.has(state) && run.phase && run.phase !== state) return `${state} (${run.phase})`;
  return run.reason ? `${state} (${run.reason})` : state;
}

export function stateBadge(run) {
  return h("span", { class: `badge state-${run.state}`, "data-state": run.state }, stateText(run));
}

export function verdictBadge(passed) {
  if (passed === true) return h("span", { class: "badge pass" }, "PASS");
  if (passed === false) return h("span", { class: "badge fail" }, "FAIL");
  return h("span", { class: "badge none" }, "no verdict");
}

/** A table from column headers and rows of cells (strings or nodes). */
export function table(headers, rows, attrs = {}) {
  return h(
    "table",
    { class: "data", ...attrs },
    h("thead", {}, h("tr", {}, headers.map((c) => h("th", { scope: "col" }, c)))),
    h(
      "tbody",
      {},
      rows.length
        ? rows.map((r) => h("tr", {}, r.map((c) => h("td", {}, c))))
        : h("tr", {}, h("td", { colspan: headers.length, class: "muted" }, "nothing yet")),
    ),
  );
}

let fieldCount = 0;

/** A labelled form control with a place for its error message (``data-path`` names it). */
export function field(label, control, { path, hint, unit } = {}) {
  // a compound control (a wrapper) names its focusable part as ``.control``
  const target = control.control instanceof HTMLElement ? control.control : control;
  fieldCount += 1;
  const id = target.id || `f-${(path || label).replace(/[^A-Za-z0-9]+/g, "-")}-${fieldCount}`;
  target.id = id;
  if (path) control.dataset.path = path;
  const err = h("p", { class: "field-error", id: `${id}-error`, hidden: true, role: "alert" });
  control.setAttribute("aria-describedby", `${id}-error`);
  target.setAttribute("aria-describedby", `${id}-error`);
  return h(
    "div",
    { class: "field" },
    h("label", { for: id }, label, unit ? h("span", { class: "unit" }, ` (${unit})`) : null),
    control,
    hint ? h("p", { class: "hint" }, hint) : null,
    err,
  );
}

export function toast(message, kind = "info", ms = 6000) {
  const box = document.getElementById("toasts");
  const el = h("div", { class: `toast ${kind}`, role: kind === "error" ? "alert" : "status" }, message);
  box.appendChild(el);
  setTimeout(() => el.remove(), ms);
}

export function debounce(fn, ms) {
  let timer = null;
  const wrapped = (...args) => {
    clearTimeout(timer);
    timer = setTimeout(() => fn(...args), ms);
  };
  wrapped.cancel = () => clearTimeout(timer);
  return wrapped;
}

export function section(title, ...children) {
  return h("section", { class: "card" }, h("h2", {}, title), ...children);
}
