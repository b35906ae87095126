// The emergency stop: a large red button on every page while a run is queued or running,
// and a keyboard shortcut that works on every page. A plain HTTP POST, so it works while
// the websockets are down.

import { activeRuns, refreshBenches, store, subscribe } from "./store.js";
import { h, mount, toast } from "./dom.js";

export const SHORTCUT = "Ctrl+Shift+X";
const SHORTCUT_ARIA = "Control+Shift+X";

let busy = false;

export async function estop() {
  if (busy || !store.session) return;
  busy = true;
  render();
  try {
    const response = await fetch("/api/estop", {
      method: "POST",
      credentials: "same-origin",
      headers: { "Content-Type": "application/json" },
      body: "{}",
    });
    const doc = await response.json().catch(() => ({}));
    if (!response.ok) throw new Error(doc.detail || `HTTP ${response.status}`);
    toast(estopSummary(doc), doc.all_confirmed ? "warn" : "error", doc.all_confirmed ? 10000 : 30000);
  } catch (err) {
    toast(`E-STOP request failed: ${err.message}. Use the hardware emergency stop.`, "error", 15000);
  } finally {
    busy = false;
    refreshBenches();
    render();
  }
}

// What the server's answer says, per bench: confirmed by the bench (with the time it took)
// or NOT CONFIRMED (and why); a bench that did not confirm keeps its order until it does.
export function estopSummary(doc) {
  const benches = doc.benches || [];
  const parts = [];
  if (!benches.length) parts.push("E-stop: no bench connected or running");
  for (const b of benches) {
    if (b.confirmed) {
      const ms = b.latency_ms == null ? "" : ` in ${b.latency_ms.toFixed(0)} ms`;
      parts.push(`${b.bench}: e-stop confirmed${ms} (${b.outcome})`);
    } else {
      parts.push(`${b.bench}: NOT CONFIRMED (${b.why_not}); use the hardware emergency stop`);
    }
  }
  if (doc.cancelled_runs.length) parts.push(`queued runs cancelled: ${doc.cancelled_runs.join(", ")}`);
  return parts.join(" · ");
}

// The bar's elements are made once and only updated: a button rebuilt on every store change
// (each bench poll, each run event) could be replaced between an operator's press and
// release, and the browser would drop that click.
let parts = null;

function barParts(bar) {
  if (parts?.bar === bar) return parts;
  const info = h("span", { class: "estop-info" });
  const button = h(
    "button",
    {
      type: "button",
      class: "estop",
      id: "estop-button",
      "aria-keyshortcuts": SHORTCUT_ARIA,
      onclick: estop,
    },
    h("span", { class: "estop-label" }, "E-STOP"),
    h("kbd", {}, SHORTCUT),
  );
  mount(bar, info, button);
  parts = { bar, info, button };
  return parts;
}

function render() {
  const bar = document.getElementById("estop-bar");
  if (!bar) return;
  const runs = activeRuns();
  const show = Boolean(store.session) && runs.length > 0;
  bar.hidden = !show;
  if (!show) return;
  const { info, button } = barParts(bar);
  const label = runs.length === 1 ? `Run ${runs[0]} is active` : `Runs ${runs.join(", ")} are active`;
  if (info.textContent !== label) info.textContent = label;
  button.disabled = busy;
}

export function installEstop() {
  subscribe(render);
  document.addEventListener(
    "keydown",
    (event) => {
      if (event.ctrlKey && event.shiftKey && !event.altKey && event.code === "KeyX") {
        event.preventDefault();
        estop();
      }
    },
    { capture: true },
  );
  render();
}
