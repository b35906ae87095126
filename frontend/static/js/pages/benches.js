// Benches: each controller worker's state, capabilities, heartbeat and loop statistics;
// admins register a bench (its token is shown once).

import { post } from "../api.js";
import { ago, field, h, mount, num } from "../dom.js";
import { onSubmit } from "../errors.js";
import { can, refreshBenches, store, subscribe } from "../store.js";

export async function render(main) {
  const listEl = h("div", { class: "grid2" });
  const draw = () => {
    if (!store.benches.length) {
      mount(listEl, h("p", { class: "muted" }, "No bench registered yet."));
      return;
    }
    mount(listEl, store.benches.map(benchCard));
  };
  main.append(h("h1", {}, "Benches"), listEl, can("admin") ? registerForm() : null);
  await refreshBenches();
  draw();
  return subscribe(draw);
}

function benchCard(b) {
  const ls = b.loop_stats || {};
  const caps = b.capabilities || {};
  return h(
    "section",
    { class: "card bench-card", "data-bench": b.name },
    h("h2", {}, b.name, " ", h("span", { class: `badge state-${b.state}` }, b.state), " ", b.connected ? h("span", { class: "badge level-ok" }, "connected") : h("span", { class: "badge state-offline" }, "not connected")),
    b.description ? h("p", { class: "muted" }, b.description) : null,
    h(
      "dl",
      { class: "kv" },
      h("dt", {}, "Current run"),
      h("dd", {}, b.current_run ? h("a", { href: `/runs/${b.current_run}` }, `Run ${b.current_run}`) : "none"),
      h("dt", {}, "Queued runs"),
      h("dd", {}, b.queued_runs.length ? b.queued_runs.join(", ") : "none"),
      h("dt", {}, "Last heartbeat"),
      h("dd", {}, ago(b.last_heartbeat_at)),
      h("dt", {}, "Software"),
      h("dd", {}, b.software_version || "—"),
      h("dt", {}, "Backend"),
      h("dd", {}, caps.backend ? `${caps.backend}${caps.simulated ? " (simulated)" : ""}, ${caps.interface || ""} ${caps.bitrate_bps ? `${num(caps.bitrate_bps / 1000, 0)} kbit/s` : ""}` : "—"),
      h("dt", {}, "Paces"),
      h("dd", {}, (caps.paces || []).join(", ") || "—"),
      h("dt", {}, "CAN bus load"),
      h("dd", {}, caps.bus_load != null ? `${num(caps.bus_load * 100, 1)} %${caps.bus_load_warning ? " (high)" : ""}` : "—"),
      h("dt", {}, "Loop (last run)"),
      h("dd", {}, ls.ticks ? `${num(ls.ticks, 0)} ticks, ${ls.overruns} overruns, period error p99 ${num(ls.period_error_p99_us, 0)} µs, CAN RTT p99 ${num(ls.can_rtt_p99_us, 0)} µs` : "—"),
    ),
  );
}

function registerForm() {
  const name = h("input", { name: "name", required: true });
  const description = h("input", { name: "description" });
  const result = h("div", { role: "status" });
  const form = h(
    "form",
    { class: "card", "aria-labelledby": "register-title" },
    h("h2", { id: "register-title" }, "Register a bench"),
    h("div", { class: "fields" }, field("Name", name, { path: "name" }), field("Description", description, { path: "description" })),
    h("p", { class: "form-error", hidden: true }),
    h("div", { class: "actions" }, h("button", { type: "submit" }, "Register")),
    result,
  );
  onSubmit(form, null, async () => {
    const b = await post("/api/benches", { name: name.value, description: description.value });
    mount(
      result,
      h("p", {}, `Bench ${b.name} registered. Its token (shown once — copy it now):`),
      h("pre", {}, b.token),
      h("p", { class: "hint" }, `Start its worker with: ddtv controller --server ws://${location.host}/ws/bench --token <token>`),
    );
    refreshBenches();
  });
  return form;
}
