// Plotly figures: the paper's Fig. 11 views (speed, total load torque, mu scatter), slope,
// the per-side views (load torque and mu per side, curvature), an open-loop experiment's
// command and torque per side, a cycle's x-y path, and the
// look shared by every plot. plotly.js comes from /static/vendor (no CDN).

export const FONT = 'system-ui, -apple-system, "Segoe UI", Roboto, "Noto Sans", "Liberation Sans", Arial, sans-serif';
export const COLORS = {
  reference: "#1b1f24",
  left: "#0060a8",
  right: "#c44e00",
  target: "#6b7280",
  actual: "#00805a",
  slope: "#7a3e9d",
  band2: "rgba(0, 128, 90, 0.16)",
  band5: "rgba(200, 140, 0, 0.13)",
};
/** Run colours for overlays (colour-blind safe, Okabe-Ito). */
export const PALETTE = ["#0060a8", "#c44e00", "#00805a", "#a3267a", "#8a6d00", "#3a9ad9", "#1b1f24"];

export const CONFIG = {
  displaylogo: false,
  responsive: true,
  modeBarButtonsToRemove: ["select2d", "lasso2d", "autoScale2d"],
};

/** Every axis: light grid; tick labels are not measured for overflow on each redraw
 * (plotly's default "hide past div" check took about a sixth of a live redraw). */
const AXIS = { gridcolor: "#e3e6ea", ticklabeloverflow: "allow" };

export function Plotly() {
  if (!window.Plotly) throw new Error("plotly.js did not load (/static/vendor/plotly.min.js)");
  return window.Plotly;
}

/** Plot type follows the page's (larger on a wall display). */
function fontScale() {
  const root = parseFloat(getComputedStyle(document.documentElement).fontSize);
  return Number.isFinite(root) ? root / 15 : 1;
}

export function layout(title, yTitle, extra = {}) {
  const k = fontScale();
  const out = {
    title: { text: title, font: { size: Math.round(15 * k) }, x: 0.01, xanchor: "left", y: 0.985, yanchor: "top", yref: "container" },
    font: { family: FONT, size: Math.round(13 * k), color: "#1b1f24" },
    margin: { l: 64, r: 20, t: title ? 66 : 20, b: 44 },
    paper_bgcolor: "#ffffff",
    plot_bgcolor: "#ffffff",
    xaxis: { title: { text: "t (s)" }, ...AXIS, zeroline: false, ...(extra.xaxis || {}) },
    yaxis: { title: { text: yTitle }, ...AXIS, zerolinecolor: "#c5cad1", ...(extra.yaxis || {}) },
    legend: { orientation: "h", x: 0, xanchor: "left", y: 1.0, yanchor: "bottom" },
    hovermode: "x unified",
    uirevision: "keep",
    ...Object.fromEntries(Object.entries(extra).filter(([key]) => key !== "xaxis" && key !== "yaxis")),
  };
  out.margin = Object.fromEntries(Object.entries(out.margin).map(([side, px]) => [side, Math.round(px * k)]));
  return out;
}

export function line(name, x, y, color, extra = {}) {
  return { type: "scatter", mode: "lines", name, x, y, line: { color, width: 1.6 }, ...extra };
}

/** The ±2 % and ±5 % bands of Figs. 11c/12c as shapes. */
export function muBands(yref = "y") {
  const band = (lim, fill) => ({
    type: "rect",
    xref: "paper",
    yref,
    x0: 0,
    x1: 1,
    y0: -lim,
    y1: lim,
    fillcolor: fill,
    line: { width: 0 },
    layer: "below",
  });
  const edge = (y, dash) => ({
    type: "line",
    xref: "paper",
    yref,
    x0: 0,
    x1: 1,
    y0: y,
    y1: y,
    line: { color: "#6b7280", width: 1, dash },
    layer: "below",
  });
  return [
    band(5, COLORS.band5),
    band(2, COLORS.band2),
    edge(2, "dot"),
    edge(-2, "dot"),
    edge(5, "dash"),
    edge(-5, "dash"),
  ];
}

export function muLayout(title) {
  return layout(title, "μ (%)", {
    shapes: muBands(),
    yaxis: { range: [-8, 8], zeroline: true },
    annotations: [
      { xref: "paper", x: 1, y: 2, text: "±2 %", showarrow: false, xanchor: "right", yanchor: "bottom", font: { size: Math.round(11 * fontScale()) } },
      { xref: "paper", x: 1, y: 5, text: "±5 %", showarrow: false, xanchor: "right", yanchor: "bottom", font: { size: Math.round(11 * fontScale()) } },
    ],
  });
}

/** The rows of the run figure, top to bottom: the paper's Fig. 11 (a)-(c) and the slope,
 * each with its share of the figure's height (paper coordinates). */
const RUN_ROWS = [
  { key: "speed", y: "y", domain: [0.725, 0.97], title: "(a) Speed tracking: reference and actual speed per side", unit: "v (km/h)" },
  { key: "torque", y: "y2", domain: [0.44, 0.665], title: "(b) Total load torque: reference (eq. 24) and actual (eq. 25)", unit: "T (N·m)" },
  { key: "mu", y: "y3", domain: [0.165, 0.38], title: "(c) Relative error of the load emulation μ (eq. 26)", unit: "μ (%)" },
  { key: "slope", y: "y4", domain: [0, 0.105], title: "Slope of the road", unit: "θ (°)" },
];

/** One figure of a run: the three views of Fig. 11 and the slope, stacked on one shared
 * time axis (one hover reads every view at a time; zoom and pan move them together).
 * ``d`` holds column arrays {t, vRef, vL, vR, tRef, tAct, mu, slope} (speeds in km/h) on
 * the times ``t``, or on times of their own in ``d.x`` ({vRef: [...], ...}: a series
 * thinned on its own, as the live window is);
 * ``stopFrom`` (optional, s): where the run stopped emulating (the rest is the ramp to the
 * safe state, shaded: its reference values are no load emulation).
 * One figure, not four: a live redraw costs plotly one layout pass instead of four. */
export function runFigure(d, { muNote = "", stopFrom = null } = {}) {
  const k = fontScale();
  const x = (key) => d.x?.[key] ?? d.t;
  const dashed = (color) => ({ line: { color, width: 1.6, dash: "dash" } });
  const data = [
    line("speed reference", x("vRef"), d.vRef, COLORS.reference, { ...dashed(COLORS.reference), legend: "legend" }),
    line("actual left", x("vL"), d.vL, COLORS.left, { legend: "legend" }),
    line("actual right", x("vR"), d.vR, COLORS.right, { legend: "legend" }),
    line("load reference", x("tRef"), d.tRef, COLORS.reference, { ...dashed(COLORS.reference), yaxis: "y2", legend: "legend2" }),
    line("actual load", x("tAct"), d.tAct, COLORS.actual, { yaxis: "y2", legend: "legend2" }),
    { type: "scatter", mode: "markers", name: "μ", x: x("mu"), y: d.mu, yaxis: "y3", showlegend: false, marker: { color: COLORS.left, size: 3.5 } },
    line("slope", x("slope"), d.slope, COLORS.slope, { yaxis: "y4", showlegend: false, line: { color: COLORS.slope, width: 1.6, shape: "hv" } }),
  ];
  return { data, layout: stackedLayout(RUN_ROWS, d, k, { muNote, stopFrom, legends: 2, stopLabel: true }) };
}

/** The rows of the per-side figure (skid steering loads the sides differently). */
const SIDE_ROWS = [
  { key: "left", y: "y", domain: [0.74, 0.97], title: "(d) Load torque, left side: reference and actual", unit: "T_l (N·m)" },
  { key: "right", y: "y2", domain: [0.45, 0.68], title: "(e) Load torque, right side: reference and actual", unit: "T_r (N·m)" },
  { key: "mu", y: "y3", domain: [0.165, 0.39], title: "(f) Relative error μ per side", unit: "μ (%)" },
  { key: "kappa", y: "y4", domain: [0, 0.105], title: "Path curvature (+ = left)", unit: "κ (1/m)" },
];

/** The per-side columns of a run, recorded in runs since skid steering came (older runs: absent or
 * empty). */
export const SIDE_COLUMNS = ["T_ref_l_Nm", "T_act_l_Nm", "T_ref_r_Nm", "T_act_r_Nm", "mu_l_pct", "mu_r_pct", "curvature_1_m"];

/** Whether ``d`` (runFigure's column arrays) holds any per-side value. */
export function hasSides(d) {
  return ["tRefL", "tActL", "tRefR", "tActR", "muL", "muR"].some((key) => (d[key] || []).some((v) => v !== null && Number.isFinite(v)));
}

/** The per-side figure of a run on one shared time axis: load torque per side (reference
 * and actual), mu per side and the path curvature. ``d`` holds {t, tRefL, tActL, tRefR,
 * tActR, muL, muR, kappa} on the times ``t`` or on times of their own in ``d.x``;
 * ``stopFrom`` as for :func:`runFigure`. */
export function sideFigure(d, { muNote = "", stopFrom = null } = {}) {
  const k = fontScale();
  const x = (key) => d.x?.[key] ?? d.t;
  const dashed = (color) => ({ line: { color, width: 1.6, dash: "dash" } });
  const data = [
    line("load reference left", x("tRefL"), d.tRefL, COLORS.reference, { ...dashed(COLORS.reference), legend: "legend" }),
    line("actual load left", x("tActL"), d.tActL, COLORS.left, { legend: "legend" }),
    line("load reference right", x("tRefR"), d.tRefR, COLORS.reference, { ...dashed(COLORS.reference), yaxis: "y2", legend: "legend2" }),
    line("actual load right", x("tActR"), d.tActR, COLORS.right, { yaxis: "y2", legend: "legend2" }),
    { type: "scatter", mode: "markers", name: "μ left", x: x("muL"), y: d.muL, yaxis: "y3", legend: "legend3", marker: { color: COLORS.left, size: 3.5 } },
    { type: "scatter", mode: "markers", name: "μ right", x: x("muR"), y: d.muR, yaxis: "y3", legend: "legend3", marker: { color: COLORS.right, size: 3.5 } },
    line("curvature", x("kappa"), d.kappa, COLORS.slope, { yaxis: "y4", showlegend: false }),
  ];
  return { data, layout: stackedLayout(SIDE_ROWS, d, k, { muNote, stopFrom, legends: 3, stopLabel: false }) };
}

/** The rows of an open-loop experiment's figure (identification, or a verification check's
 * open-loop run): no load emulation, so no reference load and no mu. */
const EXPERIMENT_ROWS = [
  { key: "left", y: "y", domain: [0.72, 0.97], title: "(a) Dynamometer torque, left side: command and reported (T_D, + braking)", unit: "T_D,l (N·m)" },
  { key: "right", y: "y2", domain: [0.39, 0.64], title: "(b) Dynamometer torque, right side: command and reported", unit: "T_D,r (N·m)" },
  { key: "speed", y: "y3", domain: [0, 0.31], title: "(c) Shaft speed per side (speed sensor)", unit: "ω (rad/s)" },
];

/** The columns of an open-loop experiment's figure: each dynamometer's command, the
 * torque its drive reports and the shaft speed sensor per side (docs/physics.md §17.1). */
export const EXPERIMENT_COLUMNS = ["T_D_cmd_l_Nm", "T_D_cmd_r_Nm", "T_D_l_Nm", "T_D_r_Nm", "omega_meas_l_rad_s", "omega_meas_r_rad_s"];

/** The figure of an open-loop experiment's run on one shared time axis: per side the
 * dynamometer's torque command against the torque it reports (what the identification
 * fits and the response check times), and the shaft speeds. ``d`` holds {t, cmdL, cmdR,
 * tDL, tDR, wL, wR} (speeds in rad/s) on the times ``t`` or on times of their own in
 * ``d.x``; ``stopFrom`` as for :func:`runFigure` (the controlled stop after the schedule). */
export function experimentFigure(d, { stopFrom = null } = {}) {
  const k = fontScale();
  const x = (key) => d.x?.[key] ?? d.t;
  const dashed = (color) => ({ line: { color, width: 1.6, dash: "dash" } });
  const data = [
    line("command left", x("cmdL"), d.cmdL, COLORS.reference, { ...dashed(COLORS.reference), legend: "legend" }),
    line("reported left", x("tDL"), d.tDL, COLORS.left, { legend: "legend" }),
    line("command right", x("cmdR"), d.cmdR, COLORS.reference, { ...dashed(COLORS.reference), yaxis: "y2", legend: "legend2" }),
    line("reported right", x("tDR"), d.tDR, COLORS.right, { yaxis: "y2", legend: "legend2" }),
    line("shaft left", x("wL"), d.wL, COLORS.left, { yaxis: "y3", legend: "legend3" }),
    line("shaft right", x("wR"), d.wR, COLORS.right, { yaxis: "y3", legend: "legend3" }),
  ];
  return { data, layout: stackedLayout(EXPERIMENT_ROWS, d, k, { muNote: "", stopFrom, legends: 3, stopLabel: false, stopText: "stop: ramp to the safe state (after the schedule)" }) };
}

/** The layout of a figure of stacked rows on one shared time axis (runFigure, sideFigure):
 * a y axis and a title per row (the mu row with ``muNote``, its +-2/+-5 % bands and their
 * labels), a legend above each of the first ``legends`` rows, the stop ramp after
 * ``stopFrom`` (labelled ``stopText``, by default when ``stopLabel``) and a spin-up before 0
 * (negative times) shaded (labelled when ``stopLabel``); the mu bands where a row is mu. */
function stackedLayout(rows, d, k, { muNote, stopFrom, legends, stopLabel, stopText = stopLabel ? "stop: ramp to the safe state (not emulation)" : null }) {
  const mu = rows.some((row) => row.key === "mu");
  const base = layout("", "", { hoversubplots: "axis", showlegend: true });
  const lay = {
    ...base,
    // the top margin keeps the first row's title and legend clear of plotly's mode bar
    margin: { l: Math.round(64 * k), r: Math.round(20 * k), t: Math.round(40 * k), b: Math.round(44 * k) },
    xaxis: { ...base.xaxis, anchor: `y${rows.length}` },
    shapes: mu ? muBands("y3") : [],
    annotations: [],
  };
  const legendAt = (row) => ({ orientation: "h", x: 1, xanchor: "right", y: row.domain[1], yanchor: "bottom", bgcolor: "rgba(255,255,255,0)", font: { size: Math.round(12 * k) } });
  rows.forEach((row, i) => {
    const axis = { ...AXIS, title: { text: row.unit }, domain: row.domain, anchor: "x", zerolinecolor: "#c5cad1" };
    if (row.key === "mu") Object.assign(axis, { range: [-8, 8], zeroline: true });
    lay[i ? `yaxis${i + 1}` : "yaxis"] = axis;
    lay.annotations.push({ xref: "paper", yref: "paper", x: 0, y: row.domain[1], xanchor: "left", yanchor: "bottom", showarrow: false, text: row.key === "mu" ? row.title + muNote : row.title, font: { size: Math.round(14 * k) } });
  });
  const tEnd = d.t?.length ? d.t[d.t.length - 1] : null;
  if (stopFrom !== null && tEnd !== null && tEnd > stopFrom) {
    lay.shapes.push({ type: "rect", xref: "x", yref: "paper", x0: stopFrom, x1: tEnd, y0: 0, y1: rows[0].domain[1], fillcolor: "rgba(107, 114, 128, 0.12)", line: { width: 0 }, layer: "below" });
    if (stopText) {
      // plotly's autorange makes room for an annotation: a label running right from a stop
      // near the end would widen the time axis past the data, so it runs left from there
      const late = stopFrom > tStartOf(d) + 0.6 * (tEnd - tStartOf(d));
      lay.annotations.push({ xref: "x", yref: "paper", x: stopFrom, y: 0.99 * rows[0].domain[1], xanchor: late ? "right" : "left", yanchor: "top", showarrow: false, text: stopText, bgcolor: "rgba(255, 255, 255, 0.75)", font: { size: Math.round(11 * k), color: "#4b5563" } });
    }
  }
  // a spin-up before the cycle: its rows have negative times (docs/physics.md §17.5)
  const tStart = d.t?.length ? d.t[0] : null;
  if (tStart !== null && tStart < 0) {
    lay.shapes.push({ type: "rect", xref: "x", yref: "paper", x0: tStart, x1: 0, y0: 0, y1: rows[0].domain[1], fillcolor: "rgba(37, 99, 235, 0.08)", line: { width: 0 }, layer: "below" });
    if (stopLabel) {
      lay.annotations.push({ xref: "x", yref: "paper", x: tStart, y: 0.99 * rows[0].domain[1], xanchor: "left", yanchor: "top", showarrow: false, text: "spin-up to the start speed (not emulation)", font: { size: Math.round(11 * k), color: "#1e40af" } });
    }
  }
  for (let i = 0; i < legends; i++) lay[i ? `legend${i + 1}` : "legend"] = legendAt(rows[i]);
  for (const y of mu ? [2, 5] : []) {
    lay.annotations.push({ xref: "paper", yref: "y3", x: 1, y, text: `±${y} %`, showarrow: false, xanchor: "right", yanchor: "bottom", font: { size: Math.round(11 * k) } });
  }
  return lay;
}

/** The first time of ``d.t`` (0 when empty). */
function tStartOf(d) {
  return d.t?.length ? d.t[0] : 0;
}

/** Column arrays (km/h for speeds) from rows of the run-file columns. */
export function columnsFrom(columns, rows, radiusM) {
  const ix = Object.fromEntries(columns.map((c, i) => [c, i]));
  const kmh = radiusM * 3.6;
  const col = (name, scale = 1) => {
    const i = ix[name];
    if (i === undefined) return rows.map(() => null);
    return rows.map((r) => (r[i] === null ? null : r[i] * scale));
  };
  return {
    t: col("t_s"),
    vRef: col("omega_ref_rad_s", kmh),
    vL: col("omega_act_l_rad_s", kmh),
    vR: col("omega_act_r_rad_s", kmh),
    vTarget: col("v_target_kmh"),
    tRef: col("T_ref_total_Nm"),
    tAct: col("T_act_total_Nm"),
    mu: col("mu_pct"),
    slope: col("slope_deg"),
    tRefL: col("T_ref_l_Nm"),
    tActL: col("T_act_l_Nm"),
    tRefR: col("T_ref_r_Nm"),
    tActR: col("T_act_r_Nm"),
    muL: col("mu_l_pct"),
    muR: col("mu_r_pct"),
    kappa: col("curvature_1_m"),
    // an open-loop experiment's (experimentFigure): the dynamometers' command and torque
    cmdL: col("T_D_cmd_l_Nm"),
    cmdR: col("T_D_cmd_r_Nm"),
    tDL: col("T_D_l_Nm"),
    tDR: col("T_D_r_Nm"),
    wL: col("omega_meas_l_rad_s"),
    wR: col("omega_meas_r_rad_s"),
  };
}

/** The path of a cycle in the plane from its target speed (km/h) and signed path curvature
 * (1/m, + = left) over t: psi' = v kappa, x' = v cos psi, y' = v sin psi, from (0, 0)
 * heading along +x, integrated by the trapezoidal rule (the heading) and the midpoint
 * heading (the position) on the samples given. A missing value counts as 0 (straight at
 * rest). Returns {x, y, psi} in m and rad. */
export function pathXY(t, vKmh, kappa) {
  const n = Math.min(t.length, vKmh.length, kappa.length);
  const x = new Array(n).fill(0);
  const y = new Array(n).fill(0);
  const psi = new Array(n).fill(0);
  const v = (i) => (vKmh[i] ?? 0) / 3.6;
  const k = (i) => kappa[i] ?? 0;
  for (let i = 1; i < n; i += 1) {
    const dt = t[i] - t[i - 1];
    psi[i] = psi[i - 1] + 0.5 * (v(i - 1) * k(i - 1) + v(i) * k(i)) * dt;
    const heading = 0.5 * (psi[i - 1] + psi[i]);
    const ds = 0.5 * (v(i - 1) + v(i)) * dt;
    x[i] = x[i - 1] + ds * Math.cos(heading);
    y[i] = y[i - 1] + ds * Math.sin(heading);
  }
  return { x, y, psi };
}

/** The x-y path figure of a cycle (equal scale on both axes). */
export function pathFigure(t, vKmh, kappa) {
  const p = pathXY(t, vKmh, kappa);
  const n = p.x.length;
  const data = [
    {
      type: "scatter",
      mode: "lines",
      name: "path",
      x: p.x,
      y: p.y,
      customdata: t.slice(0, n).map((ti, i) => [ti, kappa[i] ?? 0]),
      line: { color: COLORS.left, width: 2 },
      hovertemplate: "t %{customdata[0]:.1f} s<br>x %{x:.1f} m, y %{y:.1f} m<br>κ %{customdata[1]:.4f} 1/m<extra></extra>",
    },
    { type: "scatter", mode: "markers", name: "start", x: [p.x[0]], y: [p.y[0]], marker: { color: COLORS.actual, size: 9, symbol: "circle" }, hoverinfo: "skip" },
    { type: "scatter", mode: "markers", name: "end", x: [p.x[n - 1]], y: [p.y[n - 1]], marker: { color: COLORS.right, size: 9, symbol: "square" }, hoverinfo: "skip" },
  ];
  const lay = layout("", "y (m)", {
    margin: { l: 64, r: 20, t: 30, b: 44 },
    xaxis: { title: { text: "x (m)" }, zeroline: false },
    yaxis: { scaleanchor: "x", scaleratio: 1, zeroline: false },
    hovermode: "closest",
  });
  return { data, layout: lay, path: p };
}

/** Plotly.react into ``el``, unless the page has gone (a plot into a removed element, or
 * a purge while a plot is under way, makes plotly throw later). */
export function plot(el, data, lay) {
  if (!el || !el.isConnected) return Promise.resolve();
  const pending = Plotly().react(el, data, lay, CONFIG);
  el.plotPending = pending;
  return pending;
}

export function draw(el, fig) {
  return plot(el, fig.data, fig.layout);
}

/** Free a plot's listeners once any plot under way is done and it has left the page. */
export function purge(el) {
  if (!el || !window.Plotly) return;
  const done = () => {
    if (!el.isConnected) window.Plotly.purge(el);
  };
  Promise.resolve(el.plotPending).then(done, done);
}
