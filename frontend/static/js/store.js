// What every page shares: who is signed in, the benches (and so whether a run is active),
// the dashboard events socket and the connection state shown in the top bar.

import { get, onReachable } from "./api.js";
import { learnChoices } from "./controls.js";
import { ACTIVE } from "./dom.js";
import { describeSocket, LiveSocket } from "./live.js";

const ROLES = ["viewer", "operator", "admin"];
const BENCH_POLL_MS = 2000;

export const store = {
  session: null,
  benches: [],
  extraActive: new Set(), // runs a page knows to be active before the bench poll sees them
  reachable: true,
  events: null,
  eventState: { name: "connecting" },
  listeners: new Set(),
  eventListeners: new Set(),
  pollTimer: null,
};

let metaAnswer = null;

/** ``GET /api/meta`` (the paces, the run vocabulary and the other choices the server
 * offers), asked once; it also teaches ``dom.ACTIVE`` the active run states and the
 * forms' choices (``controls.learnChoices``). */
export function meta() {
  metaAnswer ??= get("/api/meta").then(
    (answer) => {
      ACTIVE.clear();
      for (const state of answer.active_run_states) ACTIVE.add(state);
      learnChoices(answer);
      return answer;
    },
    (err) => {
      metaAnswer = null; // asked again next time
      throw err;
    },
  );
  return metaAnswer;
}

export function can(role) {
  const s = store.session;
  return Boolean(s) && ROLES.indexOf(s.role) >= ROLES.indexOf(role);
}

export function subscribe(fn) {
  store.listeners.add(fn);
  return () => store.listeners.delete(fn);
}

/** Every /ws/events message (run states, alarms, loop statistics, run ends, bench states). */
export function onEvent(fn) {
  store.eventListeners.add(fn);
  return () => store.eventListeners.delete(fn);
}

function changed() {
  for (const fn of store.listeners) fn(store);
  renderConnection();
}

/** Ids of the queued or running runs, on every bench. */
export function activeRuns() {
  const ids = new Set(store.extraActive);
  for (const b of store.benches) {
    if (b.current_run) ids.add(b.current_run);
    for (const id of b.queued_runs || []) ids.add(id);
  }
  return [...ids].sort((a, b) => a - b);
}

export function markActive(runId, active) {
  if (active) store.extraActive.add(runId);
  else store.extraActive.delete(runId);
  changed();
}

export async function refreshBenches() {
  if (!store.session) return;
  try {
    store.benches = await get("/api/benches");
    for (const id of [...store.extraActive]) {
      if (!store.benches.some((b) => b.current_run === id || (b.queued_runs || []).includes(id))) {
        store.extraActive.delete(id);
      }
    }
  } catch {
    // reachability is reported by the API layer; keep the last list
  }
  changed();
}

let refreshQueued = null;
function refreshSoon() {
  if (refreshQueued) return;
  refreshQueued = setTimeout(() => {
    refreshQueued = null;
    refreshBenches();
  }, 150);
}

export function startShared() {
  stopShared();
  refreshBenches();
  store.pollTimer = setInterval(refreshBenches, BENCH_POLL_MS);
  store.events = new LiveSocket("/ws/events", {
    onMessage: (msg) => {
      for (const fn of store.eventListeners) fn(msg);
      if (msg.type !== "loop_stats") refreshSoon();
    },
    onState: (state) => {
      store.eventState = state;
      if (state.name === "open") refreshSoon();
      renderConnection();
    },
  }).start();
}

export function stopShared() {
  clearInterval(store.pollTimer);
  if (store.events) store.events.close();
  store.events = null;
  store.benches = [];
  store.extraActive.clear();
}

onReachable((ok) => {
  if (ok !== store.reachable) {
    store.reachable = ok;
    renderConnection();
  }
});

export function renderConnection() {
  const el = document.getElementById("conn");
  if (!el) return;
  let text;
  let kind;
  if (!store.reachable) {
    text = "server unreachable";
    kind = "bad";
  } else if (!store.session) {
    text = "server reachable";
    kind = "ok";
  } else {
    const s = store.eventState;
    text = `events: ${describeSocket(s)}`;
    kind = s.name === "open" ? "ok" : "warn";
  }
  el.className = `conn ${kind}`;
  el.dataset.state = kind;
  el.textContent = text;
}
