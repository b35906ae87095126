// Compare runs: 2+ runs overlaid on the same axes (whole vehicle, or per side: each side's
// load torque and mu), mu statistics side by side.

import { get, query, runSeries } from "../api.js";
import { h, mount, num, share, stateBadge, verdictBadge, when } from "../dom.js";
import { layout, muLayout, PALETTE, plot, purge, SIDE_COLUMNS } from "../plots.js";
import { params, setParams } from "../router.js";

const COLUMNS = ["t_s", "omega_ref_rad_s", "omega_act_l_rad_s", "omega_act_r_rad_s", "T_ref_total_Nm", "T_act_total_Nm", "mu_pct"];
const SIDE_KEYS = ["T_ref_l_Nm", "T_act_l_Nm", "T_ref_r_Nm", "T_act_r_Nm", "mu_l_pct", "mu_r_pct"];
// the two views of the overlay (a page choice, not the server's)
const VIEWS = [
  ["vehicle", "Whole vehicle"],
  ["sides", "Per side"],
];

export async function render(main) {
  const recent = await get(`/api/runs${query({ limit: 100 })}`);
  const chosen = new Set((params().get("runs") || "").split(",").map(Number).filter((n) => n > 0));
  // open-loop experiments emulate no load: there is no reference, load torque or mu to overlay
  const experiments = recent.filter((r) => r.open_loop && chosen.has(r.id)).map((r) => r.id);
  for (const id of experiments) chosen.delete(id);
  const pickEl = h("div", { class: "table-wrap picker" });
  const tableEl = h("div", { class: "table-wrap", "data-testid": "compare-table" });
  const plots = {
    speed: h("div", { class: "plot", "data-testid": "compare-speed" }),
    torque: h("div", { class: "plot", "data-testid": "compare-torque" }),
    mu: h("div", { class: "plot", "data-testid": "compare-mu" }),
  };
  const sidePlots = {
    torqueL: h("div", { class: "plot", "data-testid": "compare-torque-left" }),
    torqueR: h("div", { class: "plot", "data-testid": "compare-torque-right" }),
    muL: h("div", { class: "plot", "data-testid": "compare-mu-left" }),
    muR: h("div", { class: "plot", "data-testid": "compare-mu-right" }),
  };
  const wantView = VIEWS.some(([v]) => v === params().get("view")) ? params().get("view") : "vehicle";
  const viewSelect = h(
    "select",
    { id: "compare-view", "data-testid": "compare-view" },
    VIEWS.map(([v, label]) => h("option", { value: v, selected: v === wantView }, label)),
  );
  const sideNote = h("p", { class: "muted", "data-testid": "compare-sides-note", hidden: true });
  const vehicleBox = h("div", { class: "plots" }, h("figure", {}, plots.speed), h("figure", {}, plots.torque), h("figure", {}, plots.mu));
  const sidesBox = h(
    "div",
    { hidden: true },
    sideNote,
    h("div", { class: "plots" }, Object.values(sidePlots).map((el) => h("figure", {}, el))),
  );
  let loaded = null; // {runs, series} of the last Compare
  const status = h("p", { class: "muted", role: "status" });
  const show = h("button", { type: "button" }, "Compare");
  const candidates = recent.filter((r) => !r.open_loop && (r.stored_rows > 0 || chosen.has(r.id)));
  const leftOut = h("p", { class: "muted", "data-testid": "compare-left-out", hidden: true });
  const sayLeftOut = () => {
    leftOut.hidden = !experiments.length;
    leftOut.textContent = `Not compared: ${experiments.map((id) => `run ${id}`).join(", ")} (open-loop experiments: no load is emulated, so there is no reference, load torque or μ to overlay).`;
  };
  sayLeftOut();

  mount(
    pickEl,
    h(
      "table",
      { class: "data compact" },
      h("thead", {}, h("tr", {}, ["", "Run", "Profile", "Cycle", "Schedule · group", "State", "Ended"].map((c) => h("th", { scope: "col" }, c)))),
      h(
        "tbody",
        {},
        candidates.map((r) => {
          const box = h("input", { type: "checkbox", checked: chosen.has(r.id), "aria-label": `Compare run ${r.id}` });
          box.addEventListener("change", () => (box.checked ? chosen.add(r.id) : chosen.delete(r.id)));
          return h("tr", {}, h("td", {}, box), h("td", {}, h("a", { href: `/runs/${r.id}` }, `Run ${r.id}`)), h("td", {}, r.profile), h("td", {}, r.cycle), h("td", {}, r.schedule ? `${r.schedule} · ${r.group}` : "—"), h("td", {}, stateBadge(r)), h("td", {}, when(r.ended_at)));
        }),
      ),
    ),
  );

  const draw = async () => {
    let ids = [...chosen].sort((a, b) => a - b);
    setParams({ runs: ids.join(",") });
    if (ids.length < 2) {
      status.textContent = "Choose two runs or more.";
      return;
    }
    status.textContent = "Loading…";
    let runs = await Promise.all(ids.map((id) => get(`/api/runs/${id}`)));
    // one named by the address from beyond the picker's list may be an experiment too
    const dropped = runs.filter((r) => r.open_loop).map((r) => r.id);
    if (dropped.length) {
      for (const id of dropped) chosen.delete(id);
      experiments.push(...dropped);
      sayLeftOut();
      runs = runs.filter((r) => !r.open_loop);
      ids = runs.map((r) => r.id);
      setParams({ runs: ids.join(",") });
      if (ids.length < 2) {
        status.textContent = "Choose two runs or more.";
        return;
      }
    }
    const series = await Promise.all(ids.map((id) => runSeries(id, COLUMNS, SIDE_COLUMNS, { points: 3000 })));
    status.textContent = `${ids.length} runs on the same axes.`;
    loaded = { runs, series };
    const speed = [];
    const torque = [];
    const mu = [];
    runs.forEach((run, i) => {
      const s = series[i];
      const ix = Object.fromEntries(s.columns.map((c, j) => [c, j]));
      const kmh = run.reproduction.profile.drive_wheel_radius_m * 3.6;
      const col = (c, k = 1) => s.rows.map((r) => (r[ix[c]] === null ? null : r[ix[c]] * k));
      const t = col("t_s");
      const color = PALETTE[i % PALETTE.length];
      const tag = `run ${run.id}`;
      speed.push({ type: "scatter", mode: "lines", name: `${tag} reference`, x: t, y: col("omega_ref_rad_s", kmh), line: { color, width: 1.2, dash: "dash" }, legendgroup: tag });
      speed.push({ type: "scatter", mode: "lines", name: `${tag} actual left`, x: t, y: col("omega_act_l_rad_s", kmh), line: { color, width: 1.6 }, legendgroup: tag });
      torque.push({ type: "scatter", mode: "lines", name: `${tag} reference`, x: t, y: col("T_ref_total_Nm"), line: { color, width: 1.2, dash: "dash" }, legendgroup: tag });
      torque.push({ type: "scatter", mode: "lines", name: `${tag} actual`, x: t, y: col("T_act_total_Nm"), line: { color, width: 1.6 }, legendgroup: tag });
      mu.push({ type: "scatter", mode: "markers", name: tag, x: t, y: col("mu_pct"), marker: { color, size: 3, opacity: 0.7 } });
    });
    renderTable(tableEl, runs);
    loaded.vehicle = () =>
      Promise.all([
        plot(plots.speed, speed, layout("Speed: reference (dashed) and actual left side", "v (km/h)")),
        plot(plots.torque, torque, layout("Total load torque: reference (dashed) and actual", "T (N·m)")),
        plot(plots.mu, mu, muLayout("Relative error μ")),
      ]);
    await showView();
  };

  /** The chosen view shown, then drawn (plotly sizes a plot from its element: a plot is
   * drawn once it is visible). */
  const showView = async () => {
    const view = viewSelect.value;
    vehicleBox.hidden = view !== "vehicle";
    sidesBox.hidden = view !== "sides";
    if (!loaded) return;
    if (view === "vehicle") await loaded.vehicle();
    else await drawSides(sidePlots, sideNote, loaded.runs, loaded.series);
  };
  viewSelect.addEventListener("change", () => {
    setParams({ view: viewSelect.value === "vehicle" ? "" : viewSelect.value });
    showView();
  });
  show.addEventListener("click", draw);

  main.append(
    h("h1", {}, "Compare runs"),
    h(
      "section",
      { class: "card" },
      h("h2", {}, "Runs"),
      leftOut,
      pickEl,
      h("div", { class: "actions" }, show, h("label", { for: "compare-view" }, "View"), viewSelect, status),
    ),
    h("section", { class: "card" }, h("h2", {}, "μ statistics side by side"), tableEl),
    vehicleBox,
    sidesBox,
  );
  if (chosen.size >= 2) await draw();
  else status.textContent = "Choose two runs or more.";
  return () => [...Object.values(plots), ...Object.values(sidePlots)].forEach(purge);
}

/** Each side's load torque (reference dashed, actual) and mu, every run in its colour; a run
 * without per-side data (from before they were recorded) is named and left out. */
async function drawSides(els, note, runs, series) {
  const traces = { torqueL: [], torqueR: [], muL: [], muR: [] };
  const missing = [];
  runs.forEach((run, i) => {
    const s = series[i];
    const ix = Object.fromEntries(s.columns.map((c, j) => [c, j]));
    const col = (c) => (ix[c] === undefined ? null : s.rows.map((r) => r[ix[c]]));
    const recorded = SIDE_KEYS.some((c) => (col(c) || []).some((v) => v !== null));
    const tag = `run ${run.id}`;
    if (!recorded) {
      missing.push(tag);
      return;
    }
    const t = col("t_s");
    const color = PALETTE[i % PALETTE.length];
    for (const [key, side] of [["L", "l"], ["R", "r"]]) {
      traces[`torque${key}`].push(
        { type: "scatter", mode: "lines", name: `${tag} reference`, x: t, y: col(`T_ref_${side}_Nm`), line: { color, width: 1.2, dash: "dash" }, legendgroup: tag },
        { type: "scatter", mode: "lines", name: `${tag} actual`, x: t, y: col(`T_act_${side}_Nm`), line: { color, width: 1.6 }, legendgroup: tag },
      );
      traces[`mu${key}`].push({ type: "scatter", mode: "markers", name: tag, x: t, y: col(`mu_${side}_pct`), marker: { color, size: 3, opacity: 0.7 } });
    }
  });
  note.hidden = !missing.length;
  note.textContent = missing.length ? `Per side not recorded for ${missing.join(", ")} (runs from before per-side data): left out.` : "";
  await Promise.all([
    plot(els.torqueL, traces.torqueL, layout("Load torque, left side: reference (dashed) and actual", "T_l (N·m)")),
    plot(els.torqueR, traces.torqueR, layout("Load torque, right side: reference (dashed) and actual", "T_r (N·m)")),
    plot(els.muL, traces.muL, muLayout("Relative error μ, left side")),
    plot(els.muR, traces.muR, muLayout("Relative error μ, right side")),
  ]);
}

function renderTable(el, runs) {
  const m = (run, kind, key) => run.summary?.mu?.[kind]?.[key];
  // per side: "not recorded" for a run from before it (no per_side, or no sample in it)
  const sides = (run, f) => {
    const ps = run.summary?.mu?.per_side;
    if (!ps || !["left", "right"].some((s) => ps[s]?.raw?.n_included > 0)) return h("span", { class: "muted" }, "not recorded");
    return `${f(ps.left)} / ${f(ps.right)}`;
  };
  const rows = [
    ["Profile", (r) => `${r.profile} v${r.profile_version}`],
    ["Cycle", (r) => r.cycle],
    ["State", (r) => stateBadge(r)],
    ["Verdict", (r) => (r.criteria?.length ? verdictBadge(r.passed) : "—")],
    ["μ filtered within ±2 %", (r) => share(m(r, "filtered", "within_2pct"), 2)],
    ["μ filtered within ±5 %", (r) => share(m(r, "filtered", "within_5pct"), 2)],
    ["μ raw within ±2 %", (r) => share(m(r, "raw", "within_2pct"), 2)],
    ["μ raw within ±5 %", (r) => share(m(r, "raw", "within_5pct"), 2)],
    ["μ filtered mean", (r) => `${num(m(r, "filtered", "mean_pct"), 3)} %`],
    ["μ filtered RMS", (r) => `${num(m(r, "filtered", "rms_pct"), 3)} %`],
    ["μ filtered max |μ|", (r) => `${num(m(r, "filtered", "max_abs_pct"), 2)} %`],
    ["μ left / right filtered within ±2 %", (r) => sides(r, (x) => share(x?.filtered?.within_2pct, 2))],
    ["μ left / right filtered RMS", (r) => sides(r, (x) => `${num(x?.filtered?.rms_pct, 3)} %`)],
    ["Tracking RMS left / right", (r) => `${num(r.summary?.tracking?.left?.rms_kmh, 3)} / ${num(r.summary?.tracking?.right?.rms_kmh, 3)} km/h`],
    ["Lag left / right", (r) => `${num(r.summary?.tracking?.left?.lag_ms, 1)} / ${num(r.summary?.tracking?.right?.lag_ms, 1)} ms`],
    ["Samples", (r) => num(r.samples, 0)],
  ];
  mount(
    el,
    h(
      "table",
      { class: "data" },
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, ""), runs.map((r, i) => h("th", { scope: "col", style: `color: ${PALETTE[i % PALETTE.length]}` }, h("a", { href: `/runs/${r.id}` }, `Run ${r.id}`))))),
      h("tbody", {}, rows.map(([label, f]) => h("tr", {}, h("th", { scope: "row" }, label), runs.map((r) => h("td", {}, f(r)))))),
    ),
  );
}
