// Dashboard: benches with their state and current run, alarms, the campaign in progress.

import { get, query } from "../api.js";
import { ACTIVE, ago, duration, h, mount, num, stateBadge, when } from "../dom.js";
import { can, onEvent, store, subscribe } from "../store.js";

const POLL_MS = 2000;
const MAX_ALARMS = 30;

export async function render(main) {
  const benchesEl = h("div", { class: "grid3", "data-testid": "benches" });
  const campaignEl = h("div", { "data-testid": "campaigns" });
  const alarmsEl = h("div", { "data-testid": "alarms" });
  const recentEl = h("div", {});
  const alarms = [];
  main.append(
    h(
      "div",
      { class: "page-head" },
      h("h1", {}, "Dashboard"),
      can("operator")
        ? h("div", { class: "actions" }, h("a", { class: "button", href: "/schedules" }, "Start a schedule…"), h("a", { class: "button secondary", href: "/runs#new-run" }, "Start a single run…"))
        : null,
    ),
    h("section", { class: "card" }, h("h2", {}, "Benches"), benchesEl),
    h("div", { class: "grid2" }, h("section", { class: "card" }, h("h2", {}, "Campaign"), campaignEl), h("section", { class: "card" }, h("h2", {}, "Alarms"), alarmsEl)),
    h("section", { class: "card" }, h("h2", {}, "Recent runs"), recentEl),
  );

  const drawBenches = () => renderBenches(benchesEl, store.benches);
  const drawAlarms = () => renderAlarms(alarmsEl, alarms);
  const unsubscribe = subscribe(drawBenches);
  const unlisten = onEvent((msg) => {
    if (msg.type === "alarm") {
      alarms.unshift({ ...msg, at: new Date().toISOString() });
      alarms.length = Math.min(alarms.length, MAX_ALARMS);
      drawAlarms();
    }
    if (msg.type === "run_end" || msg.type === "run_state") refresh();
  });

  let seeded = false;
  async function refresh() {
    try {
      const [campaigns, runs] = await Promise.all([get("/api/campaigns?limit=5"), get(`/api/runs${query({ limit: 8 })}`)]);
      renderCampaigns(campaignEl, campaigns);
      renderRecent(recentEl, runs);
      if (!seeded) {
        seeded = true;
        await seedAlarms(runs, alarms);
        drawAlarms();
      }
    } catch {
      // the connection indicator shows it; keep what is shown
    }
  }
  drawBenches();
  drawAlarms();
  await refresh();
  const timer = setInterval(refresh, POLL_MS);
  return () => {
    clearInterval(timer);
    unsubscribe();
    unlisten();
  };
}

async function seedAlarms(runs, alarms) {
  for (const run of runs.filter((r) => ACTIVE.has(r.state)).slice(0, 3)) {
    for (const e of await get(`/api/runs/${run.id}/events`)) {
      if (e.kind === "alarm") alarms.push({ ...e.data, run_id: run.id, at: e.at });
    }
  }
  for (const run of runs) {
    if (run.reason && run.reason !== "operator") {
      alarms.push({ ended: true, run_id: run.id, reason: run.reason, detail: run.detail, at: run.ended_at, state: run.state });
    }
  }
  alarms.sort((a, b) => String(b.at).localeCompare(String(a.at)));
}

function renderBenches(el, benches) {
  if (!benches.length) {
    mount(el, h("p", { class: "muted" }, "No bench is registered. Start a controller worker (ddtv controller) or register one on the Benches page."));
    return;
  }
  mount(
    el,
    benches.map((b) => {
      const ls = b.loop_stats || {};
      return h(
        "article",
        { class: "bench-card", "data-bench": b.name },
        h("h3", {}, b.name, h("span", { class: `badge state-${b.state}`, "data-testid": "bench-state" }, b.state), b.connected ? null : h("span", { class: "badge state-offline" }, "not connected")),
        h(
          "dl",
          { class: "kv" },
          h("dt", {}, "Current run"),
          h("dd", {}, b.current_run ? h("a", { href: `/runs/${b.current_run}` }, `Run ${b.current_run}`) : "none"),
          h("dt", {}, "Queued"),
          h("dd", {}, b.queued_runs.length ? b.queued_runs.map((id, i) => [i ? ", " : "", h("a", { href: `/runs/${id}` }, String(id))]) : "none"),
          h("dt", {}, "Heartbeat"),
          h("dd", {}, ago(b.last_heartbeat_at)),
          h("dt", {}, "Loop"),
          h("dd", {}, ls.ticks ? `period error p99 ${num(ls.period_error_p99_us, 0)} µs · overruns ${ls.overruns}` : "—"),
        ),
      );
    }),
  );
}

function renderCampaigns(el, campaigns) {
  const running = campaigns.filter((c) => c.state === "running");
  const shown = running.length ? running : campaigns.slice(0, 1);
  if (!shown.length) {
    mount(el, h("p", { class: "muted" }, "No campaign yet. Start one from the Schedules page."));
    return;
  }
  mount(el, shown.map((c) => campaignCard(c, !running.length)));
}

export function campaignCard(c, finished) {
  const starts = c.runs.map((r) => r.started_at).filter(Boolean).sort();
  const begin = starts[0] || c.created_at;
  const end = c.ended_at ? new Date(c.ended_at).getTime() : Date.now();
  const elapsed = (end - new Date(begin).getTime()) / 1000;
  const done = c.cycle_time_done_s;
  const left = Math.max(0, c.cycle_time_total_s - done);
  // fast runs go quicker than the cycle: estimate the wall time left from the pace so far
  const remaining = c.state !== "running" ? 0 : c.pace === "realtime" || done <= 0 ? left : (elapsed / done) * left;
  const pct = Math.round(c.progress * 1000) / 10;
  const counts = {};
  for (const r of c.runs) counts[r.state] = (counts[r.state] || 0) + 1;
  return h(
    "article",
    { class: "campaign", "data-campaign": c.id },
    h("h3", {}, `${finished ? "Last campaign" : "In progress"}: ${c.schedule} `, h("span", { class: "muted" }, `(campaign ${c.id}, ${c.pace})`)),
    h("div", { class: "progress", role: "progressbar", "aria-valuemin": 0, "aria-valuemax": 100, "aria-valuenow": pct, "aria-label": "Campaign progress" }, h("span", { style: `width: ${pct}%` })),
    h(
      "dl",
      { class: "kv" },
      h("dt", {}, "Progress"),
      h("dd", { "data-testid": "campaign-progress" }, `${num(pct, 1)} % (${num(done, 1)} of ${num(c.cycle_time_total_s, 1)} s of cycle time)`),
      h("dt", {}, "Elapsed"),
      h("dd", {}, duration(elapsed)),
      h("dt", {}, "Remaining"),
      h("dd", {}, c.state === "running" ? `about ${duration(remaining)}` : `finished ${when(c.ended_at)}`),
      h("dt", {}, "Runs"),
      h("dd", {}, Object.entries(counts).map(([k, n]) => `${n} ${k}`).join(", ")),
    ),
    h(
      "ul",
      { class: "alarm-list" },
      c.runs.map((r) => h("li", {}, h("a", { href: `/runs/${r.id}` }, `Run ${r.id}`), ` ${r.group || ""} · `, stateBadge(r))),
    ),
  );
}

function renderAlarms(el, alarms) {
  if (!alarms.length) {
    mount(el, h("p", { class: "muted", "data-testid": "no-alarms" }, "No alarms."));
    return;
  }
  mount(
    el,
    h(
      "ul",
      { class: "alarm-list" },
      alarms.map((a) =>
        a.ended
          ? h("li", { class: `level-${a.state === "failed" ? "stop" : "warn"}` }, `${when(a.at)} · `, h("a", { href: `/runs/${a.run_id}` }, `Run ${a.run_id}`), ` ${a.state} (${a.reason})${a.detail ? `: ${a.detail}` : ""}`)
          : h("li", { class: `level-${a.level}` }, `${when(a.at)} · `, h("a", { href: `/runs/${a.run_id}` }, `Run ${a.run_id}`), ` ${a.level}: ${a.quantity} = ${num(a.value, 2)} (threshold ${num(a.threshold, 2)}) at t = ${num(a.t_s, 2)} s`),
      ),
    ),
  );
}

function renderRecent(el, runs) {
  mount(
    el,
    h(
      "div",
      { class: "table-wrap" },
      h(
        "table",
        { class: "data" },
        h("thead", {}, h("tr", {}, ["Run", "Created", "Profile", "Cycle", "Schedule", "Bench", "Pace", "State"].map((c) => h("th", { scope: "col" }, c)))),
        h(
          "tbody",
          {},
          runs.length
            ? runs.map((r) =>
                h(
                  "tr",
                  {},
                  h("td", {}, h("a", { href: `/runs/${r.id}` }, `Run ${r.id}`)),
                  h("td", {}, when(r.created_at)),
                  h("td", {}, r.profile),
                  h("td", {}, r.cycle),
                  h("td", {}, r.schedule ? `${r.schedule} · ${r.group}` : "—"),
                  h("td", {}, r.bench || "—"),
                  h("td", {}, r.pace),
                  h("td", {}, stateBadge(r)),
                ),
              )
            : h("tr", {}, h("td", { colspan: 8, class: "muted" }, "No runs yet.")),
        ),
      ),
    ),
  );
}
