// One run: live while it is queued or running (Fig. 11's views, slope, the per-side load
// and mu, limits, loop statistics over a rolling window), then the full run from stored
// data and its report.

import { get, post, runSeries } from "../api.js";
import { ACTIVE, debounce, duration, h, mount, num, stateBadge, toast, verdictBadge, when } from "../dom.js";
import { LiveFigures, SERIES } from "../livefig.js";
import { describeSocket, LiveSocket } from "../live.js";
import { COLORS, columnsFrom, draw, EXPERIMENT_COLUMNS, experimentFigure, hasSides, layout, line, plot, purge, runFigure, SIDE_COLUMNS, sideFigure } from "../plots.js";
import { params, setParams } from "../router.js";
import { can, markActive, meta } from "../store.js";
import { renderReport } from "./report.js";

const WINDOWS_S = [30, 60, 120, 300];
const POLL_MS = 2000;
const HZ = 50;
const LIMIT_LABELS = {
  shaft_speed_rad_s: ["Shaft speed", "rad/s"],
  dyno_torque_nm: ["Dynamometer torque", "N·m"],
  dyno_power_w: ["Dynamometer power", "W"],
  tracking_error_rad_s: ["Tracking error", "rad/s"],
  command_slope_nm_s: ["Command slope", "N·m/s"],
};
const UNCHECKED_OPEN_LOOP = "tracking_error_rad_s";
const LEVELS = ["ok", "warn", "stop", "estop"];
// the whole-vehicle columns every run has; the per-side ones (SIDE_COLUMNS) where it has them;
// an open-loop experiment's run is drawn from EXPERIMENT_COLUMNS (no load emulation)
const BASE_COLUMNS = SERIES.filter((c) => !SIDE_COLUMNS.includes(c) && !EXPERIMENT_COLUMNS.includes(c));
const EXPERIMENT_ARIA = "The open-loop experiment's run: dynamometer torque command and reported torque per side, shaft speed per side";
const NOT_RECORDED = "Per-side load torque and μ were not recorded for this run (a run from before they were added).";
// the emulated hull's speed and each track's slip (docs/physics.md §18): runs recorded
// with the vehicle columns have them
const VEHICLE_COLUMNS = ["v_vehicle_kmh", "slip_l", "slip_r"];

export async function render(main, [idText]) {
  const id = Number(idText);
  let run = await get(`/api/runs/${id}`);
  // a run always comes with its profile, and a profile always has its wheel radius
  const radiusM = run.reproduction.profile.drive_wheel_radius_m;
  const ui = skeleton(run);
  main.append(ui.root);
  let live = null;
  let poll = null;
  let gone = false;

  const showHeader = () => {
    mount(ui.state, stateBadge(run), " ", run.criteria?.length ? verdictBadge(run.passed) : null);
    ui.state.querySelector(".badge").dataset.testid = "run-state";
    ui.detail.textContent = run.detail || "";
    ui.stop.hidden = !(ACTIVE.has(run.state) && can("operator"));
  };

  const finish = async () => {
    if (gone) return;
    if (live) {
      live.stop();
      live = null;
    }
    clearInterval(poll);
    markActive(id, false);
    run = await get(`/api/runs/${id}`);
    showHeader();
    // the report first: it needs only the run's record, the stored plots fetch and draw
    // every row (seconds on a busy bench PC)
    const report = renderReport(ui.report, run);
    await showStored(ui, run, radiusM);
    await report;
  };

  const refresh = async () => {
    try {
      run = await get(`/api/runs/${id}`);
    } catch {
      return; // the connection state says why; the next poll tries again
    }
    if (gone) return;
    showHeader();
    if (!ACTIVE.has(run.state)) finish();
  };

  ui.stop.addEventListener("click", async () => {
    ui.stop.disabled = true;
    try {
      run = await post(`/api/runs/${id}/stop`);
      toast(`Stop sent to run ${id} (controlled stop).`, "info");
      showHeader();
    } catch (err) {
      toast(`Stop failed: ${err.message}`, "error");
    } finally {
      ui.stop.disabled = false;
    }
  });

  showHeader();
  if (ACTIVE.has(run.state)) {
    markActive(id, true);
    live = startLive(ui, run, radiusM, { onEnd: finish, onState: refresh });
    poll = setInterval(refresh, POLL_MS);
  } else {
    await finish();
  }

  return () => {
    gone = true;
    clearInterval(poll);
    if (live) live.stop();
    for (const el of Object.values(ui.plots)) purge(el);
  };
}

function skeleton(run) {
  const plots = {
    run: h("div", { class: "plot plot-run", id: "plot-run", "data-testid": "plot-run", role: "img", "aria-label": run.open_loop ? EXPERIMENT_ARIA : "Fig. 11 views of the run: speed per side, total load torque, relative error mu, slope" }),
    sides: h("div", { class: "plot plot-sides", id: "plot-sides", "data-testid": "plot-sides", role: "img", "aria-label": "Per-side views of the run: load torque left and right (reference and actual), relative error mu per side, path curvature" }),
    vehicle: h("div", { class: "plot plot-vehicle", id: "plot-vehicle", "data-testid": "plot-vehicle", role: "img", "aria-label": "The emulated hull: its speed against the tracks' reference speed, and the slip of each track" }),
  };
  const ui = {
    plots,
    state: h("span", { class: "run-state" }),
    detail: h("p", { class: "muted run-detail" }),
    stop: h("button", { type: "button", class: "secondary stop-button", hidden: true }, "Stop run"),
    strip: h("div", { class: "strip", "aria-label": "Live status" }),
    limits: h("div", { class: "limits" }),
    loop: h("div", { class: "loop" }),
    windowSelect: null,
    mode: h("p", { class: "mode muted" }),
    report: h("div", { class: "report" }),
    sidesNote: h("p", { class: "muted not-recorded", "data-testid": "sides-not-recorded", hidden: true }, NOT_RECORDED),
  };
  const meta = [
    ["Profile", `${run.profile} v${run.profile_version}`],
    ["Cycle", `${run.cycle} (${duration(run.duration_s)})`],
    ["Bench", run.bench || "—"],
    ["Pace", run.pace],
    ["Terrain", terrainText(run)],
    run.open_loop ? ["Experiment", `${run.open_loop} (the dynamometer torque schedule of an identification experiment or a verification check, open loop)`] : ["Controller", run.controller],
    run.schedule ? ["Schedule", `${run.schedule} · ${run.group} · repetition ${run.repetition}`] : null,
    ["Created", `${when(run.created_at)} by ${run.created_by}`],
  ].filter(Boolean);
  ui.root = h(
    "div",
    { class: "run-page" },
    h(
      "div",
      { class: "page-head" },
      h("h1", {}, `Run ${run.id} `, ui.state),
      h(
        "div",
        { class: "actions" },
        ui.stop,
        h("a", { class: "button secondary", href: `/compare?runs=${run.id}` }, "Compare…"),
        run.open_loop ? null : h("a", { class: "button secondary", href: `/validation?run=${run.id}` }, "Model validation"),
      ),
    ),
    ui.detail,
    h("dl", { class: "meta" }, meta.map(([k, v]) => h("div", {}, h("dt", {}, k), h("dd", {}, v)))),
    ui.strip,
    ui.mode,
    h("figure", { class: "run-figure" }, plots.run),
    h("figure", { class: "run-figure side-figure", hidden: true }, plots.sides),
    h("figure", { class: "run-figure vehicle-figure", hidden: true }, plots.vehicle),
    ui.sidesNote,
    h("div", { class: "grid2" }, h("section", { class: "card" }, h("h2", {}, "Limits"), ui.limits), h("section", { class: "card" }, h("h2", {}, "Loop statistics"), ui.loop)),
    ui.report,
  );
  renderLoop(ui.loop, run.loop_stats || run.summary?.loop_stats);
  renderLimits(ui.limits, run, {});
  return ui;
}

// --- live ------------------------------------------------------------------------------

function startLive(ui, run, radiusM, { onEnd, onState }) {
  const windowS = WINDOWS_S.includes(Number(params().get("window"))) ? Number(params().get("window")) : 60;
  const alarms = {};
  let socketState = { name: "connecting" };
  let points = 0;
  let lastMsgAt = 0;
  const conn = h("span", { class: "conn", "data-testid": "run-conn" });
  const clock = h("span", { "data-testid": "run-clock" });
  const slopeNow = h("span", { "data-testid": "slope-now" });
  const phase = h("span", { "data-testid": "run-phase" });
  const select = h(
    "select",
    { id: "window-select" },
    WINDOWS_S.map((s) => h("option", { value: s, selected: s === windowS }, `${s} s`)),
  );
  const figures = new LiveFigures(ui.plots, radiusM, {
    windowS,
    hz: HZ,
    experiment: Boolean(run.open_loop),
    onSides: () => {
      ui.plots.sides.closest("figure").hidden = false;
    },
    onDraw: (n) => {
      points = n;
      ui.strip.dataset.draws = String(figures.draws);
      ui.strip.dataset.drawMs = String(Math.round(figures.drawMs || 0));
      updateStrip();
    },
  });
  // The server keeps 60 s of history for a run's subscribers, in memory: a wider window,
  // or a server that restarted during the run (its history starts at the restart), is
  // filled in from the stored data of the run.
  let backfilling = false;
  const backfill = async () => {
    // the run as the page first loaded it: its stored_rows are not kept up to date here, so
    // the newest live sample says how far the run is (no live sample yet: nothing to fill)
    if (backfilling || Number.isNaN(figures.latest("t_s"))) return;
    const newest = figures.latest("t_s");
    const from = Math.max(0, newest - figures.windowS);
    const first = Number.isNaN(figures.first()) ? newest : figures.first();
    if (first - from < 1) return; // the window is (nearly) all there
    backfilling = true;
    try {
      const doc = await runSeries(run.id, run.open_loop ? ["t_s", ...EXPERIMENT_COLUMNS] : BASE_COLUMNS, run.open_loop ? [] : SIDE_COLUMNS, {
        points: Math.max(10, Math.ceil((first - from) * HZ)),
        t_from: from,
        t_to: first,
      });
      figures.prepend(doc.columns, doc.rows);
      ui.strip.dataset.backfilled = String(doc.rows.length);
    } catch {
      // the live data go on; the next history message tries again
    } finally {
      backfilling = false;
    }
  };
  select.addEventListener("change", () => {
    figures.setWindow(Number(select.value));
    setParams({ window: select.value });
    backfill();
  });
  mount(
    ui.strip,
    h("div", { class: "strip-item" }, h("span", { class: "k" }, "Link"), conn),
    h("div", { class: "strip-item" }, h("span", { class: "k" }, "Phase"), phase),
    h("div", { class: "strip-item" }, h("span", { class: "k" }, "Cycle time"), clock),
    h("div", { class: "strip-item" }, h("span", { class: "k" }, "Slope"), slopeNow),
    h("div", { class: "strip-item" }, h("label", { class: "k", for: "window-select" }, "Window"), select),
  );
  mount(ui.mode, `Live: the last ${windowS} s at ${HZ} samples/s. The full run at full rate is shown from stored data when it ends.`);

  function updateStrip() {
    const stale = socketState.name === "open" && lastMsgAt && performance.now() - lastMsgAt > 3000;
    conn.textContent = describeSocket(socketState) + (stale ? " (no data for 3 s)" : "");
    conn.className = `conn ${socketState.name === "open" ? (stale ? "warn" : "ok") : "warn"}`;
    conn.dataset.state = socketState.name;
    const t = figures.latest("t_s");
    // negative times: the spin-up to the cycle's start speed (docs/physics.md §17.5)
    const spinning = !Number.isNaN(t) && t < 0;
    clock.textContent = Number.isNaN(t)
      ? "waiting for data"
      : spinning
        ? `spin-up: ${num(-t, 1)} s to the cycle's start`
        : `${num(t, 1)} / ${num(run.duration_s, 1)} s`;
    const slope = figures.latest("slope_deg");
    slopeNow.textContent = Number.isNaN(slope) ? "—" : `${num(slope, 1)}°`;
    const state = run.phase || run.state;
    phase.textContent = spinning && state === "running" ? "spin-up" : state;
    ui.strip.dataset.points = String(points);
  }
  const staleTimer = setInterval(updateStrip, 1000);
  const refreshSoon = debounce(onState, 100);

  const socket = new LiveSocket(`/ws/runs/${run.id}?hz=${HZ}`, {
    onState: (state) => {
      socketState = state;
      updateStrip();
      if (state.name === "open") refreshSoon();
    },
    onMessage: (msg) => {
      lastMsgAt = performance.now();
      switch (msg.type) {
        case "history":
          figures.reset(msg.columns, msg.rows);
          backfill();
          break;
        case "telemetry":
          figures.push(msg.columns, msg.rows);
          break;
        case "run_state":
          run.phase = msg.state;
          updateStrip();
          refreshSoon();
          break;
        case "alarm": {
          const seen = alarms[msg.quantity];
          if (!seen || LEVELS.indexOf(msg.level) >= LEVELS.indexOf(seen.level)) alarms[msg.quantity] = msg;
          renderLimits(ui.limits, run, alarms);
          break;
        }
        case "loop_stats":
          renderLoop(ui.loop, msg.stats);
          break;
        case "run_end":
          onEnd();
          break;
        default:
          break;
      }
    },
  }).start();

  // alarms raised before this page opened
  get(`/api/runs/${run.id}/events`)
    .then((events) => {
      for (const e of events) if (e.kind === "alarm") alarms[e.data.quantity] = e.data;
      renderLimits(ui.limits, run, alarms);
    })
    .catch(() => {});
  updateStrip();
  return {
    socket,
    stop() {
      clearInterval(staleTimer);
      refreshSoon.cancel();
      socket.close();
      figures.destroy();
    },
  };
}

// --- after the run -----------------------------------------------------------------------

async function showStored(ui, run, radiusM) {
  ui.strip.replaceChildren();
  ui.strip.hidden = true;
  if (!run.stored_rows) {
    mount(ui.mode, "No stored data: the run ended before its first sample.");
    for (const el of Object.values(ui.plots)) el.closest("figure").hidden = true;
    return;
  }
  const sideBox = ui.plots.sides.closest("figure");
  mount(ui.mode, `The whole run from stored data (${num(run.stored_rows, 0)} samples at 500 Hz, decimated for the plots).`);
  const doc = run.open_loop
    ? await runSeries(run.id, ["t_s", ...EXPERIMENT_COLUMNS, "run_state"], [], { points: 4000 })
    : await runSeries(run.id, [...BASE_COLUMNS, "run_state"], SIDE_COLUMNS, { points: 4000 });
  // after the last row in the running (emulation) state the bench ramps to safe
  const running = (await meta()).run_state_codes.running;
  const stateAt = doc.columns.indexOf("run_state");
  let stopFrom = null;
  for (let i = doc.rows.length - 1; i >= 0 && stateAt >= 0; i -= 1) {
    if (doc.rows[i][stateAt] === running) {
      if (i < doc.rows.length - 1) stopFrom = doc.rows[i][0];
      break;
    }
  }
  const cols = columnsFrom(doc.columns, doc.rows, radiusM);
  const fig = run.open_loop ? experimentFigure(cols, { stopFrom }) : runFigure(cols, { stopFrom });
  ui.plots.run.dataset.stopFrom = stopFrom === null ? "" : String(stopFrom);
  ui.strip.dataset.points = String(doc.rows.length);
  await draw(ui.plots.run, fig);
  // per side: a run from before they were recorded has the columns absent or empty (an
  // experiment's figure is per side already)
  const sides = !run.open_loop && hasSides(cols);
  sideBox.hidden = !sides;
  ui.sidesNote.hidden = sides || Boolean(run.open_loop);
  if (sides) await draw(ui.plots.sides, sideFigure(cols, { stopFrom }));
  else purge(ui.plots.sides);
  if (!run.open_loop) await showVehicle(ui.plots.vehicle, run, radiusM);
  renderLoop(ui.loop, run.loop_stats || run.summary?.loop_stats);
  renderLimits(ui.limits, run, await alarmsOf(run.id));
}

function terrainText(run) {
  const limited = run.summary?.traction_limited_s;
  const tail = limited === undefined || limited === null ? "" : ` · traction limited ${num(limited, 1)} s`;
  return `${run.terrain || "hard"}${tail}`;
}

/** The hull speed and the track slip per side, where the run recorded them. */
async function showVehicle(el, run, radiusM) {
  const box = el.closest("figure");
  let doc;
  try {
    doc = await runSeries(run.id, ["t_s", "omega_ref_rad_s"], VEHICLE_COLUMNS, { points: 4000 });
  } catch {
    doc = null;
  }
  const ix = doc ? Object.fromEntries(doc.columns.map((c, i) => [c, i])) : {};
  const recorded = VEHICLE_COLUMNS.every((c) => c in ix);
  box.hidden = !recorded;
  el.dataset.drawn = "false";
  if (!recorded) {
    purge(el);
    return;
  }
  const col = (name, scale = 1) => doc.rows.map((r) => (r[ix[name]] === null ? null : r[ix[name]] * scale));
  const t = col("t_s");
  const data = [
    line("hull speed", t, col("v_vehicle_kmh"), COLORS.actual),
    line("track reference speed (ω R)", t, col("omega_ref_rad_s", radiusM * 3.6), COLORS.reference, { line: { color: COLORS.reference, width: 1.2, dash: "dot" } }),
    line("slip left", t, col("slip_l"), COLORS.left, { yaxis: "y2" }),
    line("slip right", t, col("slip_r"), COLORS.right, { yaxis: "y2" }),
  ];
  const lay = layout("Emulated hull: speed and track slip", "v (km/h)", { yaxis: { domain: [0.55, 1] } });
  lay.yaxis2 = { title: { text: "slip (0..1)" }, domain: [0, 0.42], anchor: "x", range: [0, 1], gridcolor: "#e3e6ea" };
  await plot(el, data, lay);
  el.dataset.drawn = "true";
}

async function alarmsOf(runId) {
  const out = {};
  try {
    for (const e of await get(`/api/runs/${runId}/events`)) {
      if (e.kind !== "alarm") continue;
      const seen = out[e.data.quantity];
      if (!seen || LEVELS.indexOf(e.data.level) >= LEVELS.indexOf(seen.level)) out[e.data.quantity] = e.data;
    }
  } catch {
    // no events: leave the table as "ok"
  }
  return out;
}

// --- panels --------------------------------------------------------------------------------

function renderLimits(el, run, alarms) {
  const limits = run.reproduction?.bench_parameters?.limits || {};
  const rows = Object.entries(limits).map(([key, levels]) => {
    const [label, unit] = LIMIT_LABELS[key] || [key, ""];
    const a = alarms[key];
    const level = a ? a.level : "ok";
    // an open-loop experiment has no reference speed: its tracking error is not watched
    const unchecked = !a && run.open_loop && key === UNCHECKED_OPEN_LOOP;
    const status = a ? `${level} at t = ${num(a.t_s, 2)} s (${num(a.value, 1)} vs ${num(a.threshold, 1)})` : unchecked ? "not checked" : "within limits";
    return h(
      "tr",
      { class: `limit-${level}` },
      h("th", { scope: "row" }, label),
      ["warn", "stop", "estop"].map((lv) => h("td", {}, levels?.[lv] == null ? "—" : num(levels[lv], Math.abs(levels[lv]) < 10 ? 1 : 0))),
      h("td", {}, unit),
      h("td", {}, h("span", { class: unchecked ? "badge none" : `badge level-${level}` }, status)),
    );
  });
  const extra = Object.keys(alarms).filter((k) => !(k in limits));
  for (const key of extra) {
    const a = alarms[key];
    rows.push(h("tr", { class: `limit-${a.level}` }, h("th", { scope: "row" }, key), h("td", { colspan: 4 }, ""), h("td", {}, h("span", { class: `badge level-${a.level}` }, `${a.level} (${num(a.value, 1)})`))));
  }
  const worst = Object.values(alarms).reduce((w, a) => Math.max(w, LEVELS.indexOf(a.level)), 0);
  mount(
    el,
    h("p", { class: `limit-summary level-${LEVELS[worst]}`, "data-testid": "limit-status" }, worst ? `Limit ${LEVELS[worst]} raised` : "All limits OK"),
    h(
      "table",
      { class: "data compact" },
      h("thead", {}, h("tr", {}, ["Quantity", "warn", "stop", "e-stop", "unit", "status"].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, rows),
    ),
    run.open_loop && !alarms[UNCHECKED_OPEN_LOOP] ? h("p", { class: "muted", "data-testid": "limit-unchecked" }, "Tracking error is not checked on an open-loop experiment: it has no reference speed.") : null,
  );
}

function renderLoop(el, stats) {
  if (!stats) {
    mount(el, h("p", { class: "muted" }, "No loop statistics yet (the worker sends them about once a second)."));
    return;
  }
  const us = (key) => (stats[key] == null ? "—" : `${num(stats[key], 0)} µs`);
  mount(
    el,
    h(
      "table",
      { class: "data compact", "data-testid": "loop-stats" },
      h("thead", {}, h("tr", {}, ["", "p50", "p99", "max"].map((c) => h("th", { scope: "col" }, c)))),
      h(
        "tbody",
        {},
        h("tr", {}, h("th", { scope: "row" }, "Period error"), h("td", {}, us("period_error_p50_us")), h("td", {}, us("period_error_p99_us")), h("td", {}, us("period_error_max_us"))),
        h("tr", {}, h("th", { scope: "row" }, "Compute"), h("td", {}, us("compute_p50_us")), h("td", {}, us("compute_p99_us")), h("td", {}, us("compute_max_us"))),
        h("tr", {}, h("th", { scope: "row" }, "CAN round trip"), h("td", {}, us("can_rtt_p50_us")), h("td", {}, us("can_rtt_p99_us")), h("td", {}, us("can_rtt_max_us"))),
      ),
    ),
    h("p", {}, `Ticks ${num(stats.ticks, 0)} · overruns ${num(stats.overruns, 0)} · skipped ${num(stats.skipped, 0)}`),
  );
}
