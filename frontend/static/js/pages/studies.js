// Studies (docs/studies.md): many batch simulations of one base run with parameters varied,
// run by the server on its cluster. The list with each study's progress, the form that
// submits one (operator), and a study's page: its results table, downloads and plots.

import { get, post } from "../api.js";
import { duration, field, h, mount, num, share, when } from "../dom.js";
import { onSubmit } from "../errors.js";
import { layout, PALETTE, plot, purge } from "../plots.js";
import { navigate } from "../router.js";
import { can } from "../store.js";

const POLL_MS = 1500;

const EXAMPLE = {
  name: "mass",
  base: { profile: "20t", cycle: "pivot", bench: "paper" },
  vary: [{ path: "profile.mass_kg", values: [18000, 20000] }],
};

/** The study states as the run badges show them. */
const STATE_CLASS = { running: "state-running", finished: "state-completed", failed: "state-failed", interrupted: "state-aborted" };

/** Result columns shown in the table after the varied ones (docs/studies.md, "Results"). */
const RESULT_COLUMNS = [
  ["mu.filtered.rms_pct", "μ filtered RMS (%)", (v) => num(v, 3)],
  ["mu.filtered.within_2pct", "μ filtered within ±2 %", (v) => share(v)],
  ["mu.per_side.left.filtered.rms_pct", "μ left filtered RMS (%)", (v) => num(v, 3)],
  ["mu.per_side.right.filtered.rms_pct", "μ right filtered RMS (%)", (v) => num(v, 3)],
  ["tracking.left.rms_kmh", "Tracking left RMS (km/h)", (v) => num(v, 3)],
  ["tracking.right.rms_kmh", "Tracking right RMS (km/h)", (v) => num(v, 3)],
  ["run_time_s", "Run time (s)", (v) => num(v, 2)],
];
const MU = "mu.filtered.rms_pct";
const SIDES = [
  ["mu.per_side.left.filtered.rms_pct", "left"],
  ["mu.per_side.right.filtered.rms_pct", "right"],
];

export async function render(main, [studyId]) {
  return studyId ? renderStudy(main, studyId) : renderList(main);
}

function stateBadge(study) {
  return h("span", { class: `badge ${STATE_CLASS[study.state] || ""}`, "data-state": study.state }, study.state);
}

function progress(study) {
  const pct = study.n_variants ? (100 * study.done) / study.n_variants : 0;
  return h(
    "div",
    { class: "study-progress" },
    h("div", { class: "progress", role: "progressbar", "aria-valuemin": 0, "aria-valuemax": study.n_variants, "aria-valuenow": study.done, "aria-label": `Study ${study.id} progress` }, h("span", { style: `width: ${pct.toFixed(1)}%` })),
    h("span", { class: "muted" }, `${study.done} of ${study.n_variants} variants`),
  );
}

/** Repeat ``fn`` every POLL_MS while it answers true; the returned function stops it. */
function poller(fn) {
  let timer = null;
  let stopped = false;
  const tick = async () => {
    let again = false;
    try {
      again = await fn();
    } catch {
      again = true; // the server may be busy: ask again
    }
    if (again && !stopped) timer = setTimeout(tick, POLL_MS);
  };
  return {
    start: () => {
      clearTimeout(timer);
      if (!stopped) timer = setTimeout(tick, POLL_MS);
    },
    stop: () => {
      stopped = true;
      clearTimeout(timer);
    },
  };
}

// --- the list --------------------------------------------------------------------------

async function renderList(main) {
  const listEl = h("div", { class: "table-wrap", "data-testid": "study-list" });
  const show = (studies) => {
    mount(
      listEl,
      h(
        "table",
        { class: "data", "data-testid": "study-table" },
        h("thead", {}, h("tr", {}, ["Study", "Name", "State", "Progress", "Completed · unstable · errors", "Cluster", "Started", "Wall time"].map((c) => h("th", { scope: "col" }, c)))),
        h(
          "tbody",
          {},
          studies.length
            ? [...studies].reverse().map((s) =>
                h(
                  "tr",
                  { "data-study": s.id },
                  h("td", {}, h("a", { href: `/studies/${s.id}` }, s.id)),
                  h("td", {}, s.name),
                  h("td", {}, stateBadge(s)),
                  h("td", {}, progress(s)),
                  h("td", {}, s.state === "finished" ? `${s.completed} · ${s.unstable} · ${s.errors}` : "—"),
                  h("td", {}, s.scheduler),
                  h("td", {}, when(s.started)),
                  h("td", {}, duration(s.wall_s)),
                ),
              )
            : h("tr", {}, h("td", { colspan: 8, class: "muted" }, "No study yet.")),
        ),
      ),
    );
  };
  const load = async () => {
    const studies = await get("/api/studies");
    show(studies);
    return studies.some((s) => s.state === "running");
  };
  const poll = poller(load);
  main.append(
    h("h1", {}, "Studies"),
    h("p", { class: "muted" }, "One base emulation run many times with parameters varied, on the server's cluster: the answer is a table (one row a variant) and plots. The same studies run from the command line with ddtv study run."),
    h("section", { class: "card" }, h("h2", {}, "Studies"), listEl),
    ...(can("operator") ? [submitForm()] : []), // viewers see the studies, not the form
  );
  if (await load()) poll.start();
  return () => poll.stop();
}

function submitForm() {
  const text = h("textarea", { rows: 12, spellcheck: "false", id: "study-json" });
  text.value = JSON.stringify(EXAMPLE, null, 2);
  const submit = h("button", { type: "submit" }, "Run study");
  const form = h(
    "form",
    { class: "card", id: "new-study", "aria-labelledby": "new-study-title", novalidate: true },
    h("h2", { id: "new-study-title" }, "Run a study"),
    field("Study (JSON)", text, {
      path: "study",
      hint: "The study file as JSON (docs/studies.md): base (profile, cycle, terrain, bench, controller, initial_speed_kmh), mode (grid | random), seed, samples, and vary: each a path (profile.mass_kg, bench.delays.command_samples, cycle, …) with values, range {from, to, steps} or distribution.",
    }),
    h("p", { class: "form-error", hidden: true, role: "alert", "data-testid": "study-error" }),
    h("div", { class: "actions" }, submit),
  );
  onSubmit(form, submit, async () => {
    let body;
    try {
      body = JSON.parse(text.value);
    } catch (err) {
      throw new Error(`The study is not valid JSON: ${err.message}`);
    }
    const study = await post("/api/studies", body);
    navigate(`/studies/${study.id}`);
  });
  return form;
}

// --- one study -------------------------------------------------------------------------

async function renderStudy(main, studyId) {
  const head = h("div", { class: "page-head" });
  const summary = h("div", { "data-testid": "study-summary" });
  const results = h("div", { "data-testid": "study-results" });
  const plotsEl = h("div", { class: "plots", "data-testid": "study-plots" });
  const plotted = [];
  let shown = false;
  const show = async (study) => {
    mount(head, h("h1", {}, `Study ${study.name} `, stateBadge(study)));
    mount(
      summary,
      h(
        "dl",
        { class: "kv" },
        h("dt", {}, "Study"),
        h("dd", {}, study.id),
        h("dt", {}, "Progress"),
        h("dd", {}, progress(study)),
        h("dt", {}, "Cluster"),
        h("dd", {}, study.scheduler),
        h("dt", {}, "Started"),
        h("dd", {}, when(study.started)),
        h("dt", {}, "Finished"),
        h("dd", {}, study.finished ? `${when(study.finished)} (${duration(study.wall_s)})` : "—"),
        study.state === "finished" ? [h("dt", {}, "Variants"), h("dd", {}, `${study.completed} completed, ${study.unstable} unstable, ${study.errors} errors`)] : null,
      ),
      study.detail ? h("p", { class: "form-error" }, study.detail) : null,
      study.state === "interrupted" ? h("p", { class: "muted" }, "The server stopped while the study ran: submit it again to run it.") : null,
    );
    if (study.state === "finished" && !shown) {
      shown = true;
      const csv = await get(`/api/studies/${studyId}/results.csv`);
      showResults(results, plotsEl, plotted, studyId, parseCsv(csv));
    }
    return study.state === "running";
  };
  const poll = poller(async () => show(await get(`/api/studies/${studyId}`)));
  main.append(
    head,
    h("p", {}, h("a", { href: "/studies" }, "← All studies")),
    h("section", { class: "card" }, summary),
    h("section", { class: "card" }, h("h2", {}, "Results"), results),
    plotsEl,
  );
  mount(results, h("p", { class: "muted" }, "The table and the plots follow once every variant has run."));
  if (await show(await get(`/api/studies/${studyId}`))) poll.start();
  return () => {
    poll.stop();
    plotted.forEach(purge);
  };
}

function showResults(el, plotsEl, plotted, studyId, { header, rows }) {
  // the varied columns stand between "variant" and "status" (docs/studies.md, "Results")
  const varied = header.slice(header.indexOf("variant") + 1, header.indexOf("status"));
  const extra = RESULT_COLUMNS.filter(([c]) => header.includes(c));
  const fmt = (v) => (v === null ? "—" : typeof v === "number" ? String(Number(v.toPrecision(6))) : String(v));
  mount(
    el,
    h(
      "p",
      { class: "actions" },
      h("a", { href: `/api/studies/${studyId}/results.csv`, download: `study-${studyId}.csv`, class: "button secondary" }, "Download CSV"),
      h("a", { href: `/api/studies/${studyId}/results.parquet`, download: `study-${studyId}.parquet`, class: "button secondary" }, "Download Parquet"),
    ),
    h(
      "div",
      { class: "table-wrap" },
      h(
        "table",
        { class: "data", "data-testid": "study-rows" },
        h("thead", {}, h("tr", {}, ["Variant", ...varied, "Status", ...extra.map(([, label]) => label), "Error"].map((c) => h("th", { scope: "col" }, c)))),
        h(
          "tbody",
          {},
          rows.map((r) =>
            h(
              "tr",
              { "data-variant": r.variant },
              h("td", {}, fmt(r.variant)),
              varied.map((c) => h("td", {}, fmt(r[c]))),
              h("td", {}, h("span", { class: `badge ${r.status === "completed" ? "state-completed" : r.status === "unstable" ? "state-aborted" : "state-failed"}` }, r.status ?? "—")),
              extra.map(([c, , f]) => h("td", {}, f(r[c]))),
              h("td", {}, r.error ?? ""),
            ),
          ),
        ),
      ),
    ),
  );
  const figs = [];
  varied.forEach((param, i) => figs.push({ id: `study-plot-${i}`, fig: muAgainst(param, rows) }));
  if (varied.length === 2) figs.push({ id: "study-heatmap", fig: heatmap(varied[0], varied[1], rows) });
  mount(
    plotsEl,
    figs.map(({ id }) => {
      const div = h("div", { class: "plot", id, "data-testid": id });
      plotted.push(div);
      return h("figure", {}, div);
    }),
  );
  for (const { id, fig } of figs) plot(document.getElementById(id), fig.data, fig.layout);
}

/** Filtered mu RMS (both sides together, and each side) against one varied parameter. */
function muAgainst(param, rows) {
  const ok = rows.filter((r) => r[MU] !== null && r[param] !== null);
  const x = ok.map((r) => r[param]);
  const marker = (color, symbol) => ({ color, size: 8, symbol });
  const data = [
    { type: "scatter", mode: "markers", name: "μ filtered RMS", x, y: ok.map((r) => r[MU]), marker: marker(PALETTE[6], "circle") },
    ...SIDES.filter(([c]) => ok.some((r) => r[c] !== undefined)).map(([c, side], i) => ({ type: "scatter", mode: "markers", name: side, x, y: ok.map((r) => r[c]), marker: marker(PALETTE[i], i ? "diamond" : "square") })),
  ];
  return { data, layout: layout(`Filtered μ RMS against ${param}`, "μ filtered RMS (%)", { xaxis: { title: { text: param } }, hovermode: "closest" }) };
}

/** The mean filtered mu RMS over the levels of two varied parameters. */
function heatmap(a, b, rows) {
  const levels = (c) => [...new Set(rows.map((r) => r[c]).filter((v) => v !== null))].sort((p, q) => (p < q ? -1 : p > q ? 1 : 0));
  const xs = levels(a);
  const ys = levels(b);
  const z = ys.map((yv) =>
    xs.map((xv) => {
      const vals = rows.filter((r) => r[a] === xv && r[b] === yv && r[MU] !== null).map((r) => r[MU]);
      return vals.length ? vals.reduce((s, v) => s + v, 0) / vals.length : null;
    }),
  );
  const data = [{ type: "heatmap", x: xs.map(String), y: ys.map(String), z, colorscale: "Viridis", colorbar: { title: { text: "μ RMS (%)" } }, hovertemplate: `${a} %{x}<br>${b} %{y}<br>μ filtered RMS %{z:.3f} %<extra></extra>` }];
  return { data, layout: layout(`Mean filtered μ RMS over ${a} and ${b}`, b, { xaxis: { title: { text: a }, type: "category" }, yaxis: { type: "category" }, hovermode: "closest" }) };
}

/** The server's results CSV (pyarrow: a header row, strings quoted, nulls empty) as rows of
 * numbers, booleans, strings and nulls keyed by column. */
export function parseCsv(text) {
  const records = [];
  let rec = [];
  let cell = "";
  let quoted = false;
  let wasQuoted = false;
  const endCell = () => {
    rec.push(wasQuoted ? cell : convert(cell));
    cell = "";
    wasQuoted = false;
  };
  for (let i = 0; i < text.length; i += 1) {
    const ch = text[i];
    if (quoted) {
      if (ch === '"' && text[i + 1] === '"') {
        cell += '"';
        i += 1;
      } else if (ch === '"') quoted = false;
      else cell += ch;
    } else if (ch === '"') {
      quoted = true;
      wasQuoted = true;
    } else if (ch === ",") endCell();
    else if (ch === "\n" || ch === "\r") {
      if (ch === "\r" && text[i + 1] === "\n") i += 1;
      endCell();
      records.push(rec);
      rec = [];
    } else cell += ch;
  }
  if (cell !== "" || rec.length) {
    endCell();
    records.push(rec);
  }
  const [header = [], ...body] = records;
  const names = header.map(String);
  return { header: names, rows: body.map((r) => Object.fromEntries(names.map((n, i) => [n, r[i] ?? null]))) };
}

function convert(raw) {
  if (raw === "") return null;
  if (raw === "true") return true;
  if (raw === "false") return false;
  const n = Number(raw);
  return Number.isNaN(n) ? raw : n;
}
