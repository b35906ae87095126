// A finished run's report: verdict and criteria, mu statistics (whole vehicle and per side),
// the steering summary of a run that turns, tracking, the Table 3 style window tables,
// energy, ERI, model validation, events and the downloads.

import { get } from "../api.js";
import { h, mount, num, share, table, verdictBadge, when } from "../dom.js";

export async function renderReport(el, run) {
  const s = run.summary || {};
  const mu = s.mu || {};
  const downloads = h(
    "section",
    { class: "card" },
    h("h2", {}, "Downloads"),
    h(
      "ul",
      { class: "downloads" },
      h("li", {}, h("a", { href: `/api/runs/${run.id}/report.pdf`, download: `run-${run.id}.pdf`, class: "button" }, "Report (PDF)")),
      h("li", {}, h("a", { href: `/api/runs/${run.id}/report.csv`, download: `run-${run.id}.csv`, class: "button secondary" }, "All samples (CSV)")),
      run.stored_rows
        ? h("li", {}, h("a", { href: `/api/runs/${run.id}/data.mf4`, download: `run-${run.id}.mf4`, class: "button secondary" }, "ASAM MDF4 (.mf4)"))
        : null,
    ),
  );
  const verdict = h(
    "section",
    { class: "card" },
    h("h2", {}, "Verdict ", verdictBadge(run.passed)),
    run.criteria?.length
      ? table(
          ["Criterion", "Value", "Result"],
          run.criteria.map((c) => [
            c.label || `${c.metric} ${c.op} ${c.threshold}`,
            c.value === undefined ? "—" : `${num(c.value, 4)} (${c.metric} ${c.op} ${c.threshold})`,
            c.passed === undefined ? "—" : verdictBadge(c.passed),
          ]),
        )
      : h("p", { class: "muted" }, "No acceptance criteria for this run."),
  );
  const muRow = (label, key, f) => [label, f(mu.raw?.[key]), f(mu.filtered?.[key])];
  const muCard = h(
    "section",
    { class: "card" },
    h("h2", {}, "Load emulation error μ (eq. 26)"),
    mu.raw
      ? table(
          ["", "raw", `filtered (${mu.filter || "low-pass"})`],
          [
            muRow("within ±2 %", "within_2pct", (v) => share(v, 2)),
            muRow("within ±5 %", "within_5pct", (v) => share(v, 2)),
            muRow("mean", "mean_pct", (v) => `${num(v, 3)} %`),
            muRow("RMS", "rms_pct", (v) => `${num(v, 3)} %`),
            muRow("max |μ|", "max_abs_pct", (v) => `${num(v, 2)} %`),
            muRow("samples included", "n_included", (v) => num(v, 0)),
            muRow(`excluded (|T_ref| < ${num(mu.exclusion_nm, 0)} N·m)`, "n_excluded", (v) => num(v, 0)),
          ],
          { "data-testid": "mu-table" },
        )
      : h("p", { class: "muted" }, "No analysis (the run has no cycle samples)."),
  );
  const sideMu = perSideMu(mu);
  const steering = steeringCard(s.steering);
  const sideWindows = perSideWindows(s.windows_per_side);
  const tr = s.tracking || {};
  const tracking = h(
    "section",
    { class: "card" },
    h("h2", {}, "Speed tracking"),
    table(
      ["Side", "RMS error", "max |error|", "lag"],
      ["left", "right"].map((side) => [
        side,
        `${num(tr[side]?.rms_kmh, 3)} km/h`,
        `${num(tr[side]?.max_abs_kmh, 3)} km/h`,
        `${num(tr[side]?.lag_ms, 1)} ms`,
      ]),
    ),
  );
  const windows = h(
    "section",
    { class: "card" },
    h("h2", {}, "Window table (Table 3 style)"),
    table(
      ["Time range (s)", "Slope", "Reference load (N·m)", "Actual load (N·m)", "Relative error", "Road load only (N·m)"],
      (s.windows || []).map((w) => [
        `${num(w.start_s, 0)}–${num(w.end_s, 0)}`,
        `${num(w.slope_deg, 1)}°`,
        num(w.reference_load_nm, 2),
        num(w.actual_load_nm, 2),
        `${num(w.error_pct, 2)} %`,
        num(w.road_load_only_nm, 2),
      ]),
      { "data-testid": "window-table" },
    ),
  );
  const e = s.energy_kwh || {};
  const energy = h(
    "section",
    { class: "card" },
    h("h2", {}, "Energy"),
    table(
      ["", "left", "right"],
      [
        ["drive (kWh)", num(e.drive_l_kwh, 4), num(e.drive_r_kwh, 4)],
        ["regenerated (kWh)", num(e.regen_l_kwh, 4), num(e.regen_r_kwh, 4)],
      ],
    ),
  );
  const eri = s.eri_kg_m2 || {};
  const eriCard = h(
    "section",
    { class: "card" },
    h("h2", {}, "Equivalent rotational inertia"),
    table(
      ["Part", "kg·m²"],
      [
        ["body", num(eri.body, 1)],
        ["track per side (front, upper, rear, lower)", `${num(eri.track_side, 1)} (${num(eri.track_front, 1)}, ${num(eri.track_upper, 1)}, ${num(eri.track_rear, 1)}, ${num(eri.track_lower, 1)})`],
        ["road wheels per side", num(eri.roadwheels_side, 1)],
        ["total / per side", `${num(eri.total, 1)} / ${num(eri.side, 1)}`],
      ],
    ),
  );
  const validation = h("section", { class: "card", "data-testid": "report-validation" });
  const drawValidation = (v) => mount(
    validation,
    h("h2", {}, "Model validation (Section 6.2)"),
    !v
      ? h("p", { class: "muted" }, run.stored_rows ? "Being computed after the run…" : "No data to validate.")
      : v.status === "failed"
        ? h("p", { class: "form-error" }, `Validation failed: ${v.error}`)
        : table(
            ["Side", "RMSE", "max |error|", "NRMSE"],
            ["left", "right"].map((side) => [side, `${num(v[side]?.rmse_kmh, 3)} km/h`, `${num(v[side]?.max_abs_kmh, 3)} km/h`, share(v[side]?.nrmse, 2)]),
          ),
    v?.held_samples
      ? h("p", { class: "muted", "data-testid": "validation-held" }, `${v.held_samples} sample periods have no row (deadlines the loop skipped): the replay held the last inputs through them and compared only recorded samples.`)
      : null,
    h("p", {}, h("a", { href: `/validation?run=${run.id}` }, "Figs. 14–15: simulated vs measured speed")),
  );
  drawValidation(run.validation);
  if (!run.validation && run.stored_rows && !run.open_loop) waitValidation(run.id, validation, drawValidation);
  const events = h("section", { class: "card" }, h("h2", {}, "Events"), h("p", { class: "muted" }, "loading…"));
  mount(
    el,
    h("h2", { class: "report-title" }, `Report: ${run.state}${run.reason ? ` (${run.reason})` : ""}, ended ${when(run.ended_at)}`),
    h(
      "div",
      { class: "grid2" },
      // an identification experiment is no emulation: none of the load-emulation figures apply
      run.open_loop
        ? [downloads, experimentCard(run), events]
        : [verdict, downloads, muCard, sideMu, steering, terrainCard(run), tracking, windows, sideWindows, energy, eriCard, validation, events],
    ),
    h("details", { class: "card" }, h("summary", {}, "Reproduction record"), h("pre", {}, JSON.stringify(run.reproduction, null, 2))),
  );
  try {
    const list = await get(`/api/runs/${run.id}/events`);
    mount(
      events,
      h("h2", {}, "Events"),
      table(
        ["At", "Sample", "Event"],
        list.map((ev) => [when(ev.at), ev.k ?? "—", describeEvent(ev)]),
      ),
    );
  } catch (err) {
    mount(events, h("h2", {}, "Events"), h("p", { class: "form-error" }, err.message));
  }
}

/** mu per side (eq. 26 from each side's own load, docs/physics.md §16.6). */
function perSideMu(mu) {
  const card = h("section", { class: "card", "data-testid": "mu-sides" }, h("h2", {}, "Load emulation error μ per side"));
  const sides = mu.per_side;
  const recorded = sides && ["left", "right"].some((side) => sides[side]?.raw?.n_included > 0);
  if (!recorded) {
    card.append(h("p", { class: "muted not-recorded", "data-testid": "mu-sides-not-recorded" }, "Not recorded: this run has no per-side μ (a run from before it was added, or no cycle samples)."));
    return card;
  }
  const pct = (v, d) => (v === null || v === undefined ? "—" : `${num(v, d)} %`);
  card.append(
    table(
      ["Side", "filtered within ±2 %", "filtered within ±5 %", "filtered RMS", "filtered max |μ|", "raw within ±2 %", "raw RMS", "samples (excluded)"],
      ["left", "right"].map((side) => {
        const m = sides[side] || {};
        return [
          side,
          share(m.filtered?.within_2pct, 2),
          share(m.filtered?.within_5pct, 2),
          pct(m.filtered?.rms_pct, 3),
          pct(m.filtered?.max_abs_pct, 2),
          share(m.raw?.within_2pct, 2),
          pct(m.raw?.rms_pct, 3),
          `${num(m.raw?.n_included, 0)} (${num(m.raw?.n_excluded, 0)})`,
        ];
      }),
      { "data-testid": "mu-side-table" },
    ),
    h("p", { class: "hint" }, `Each side's μ against its own reference load; samples with |T_ref| below ${num(sides.left?.exclusion_nm ?? mu.exclusion_nm / 2, 0)} N·m on that side excluded.`),
  );
  return card;
}

/** The summary's terrain statistics (one column per terrain the run drove on) and its time
 * traction limited; nothing for a run from before terrains. */
function terrainCard(run) {
  const s = run.summary || {};
  if (s.terrain === undefined && s.traction_limited_s === undefined) return null;
  const flat = (doc, prefix = "") =>
    Object.entries(doc || {}).flatMap(([k, v]) => (v && typeof v === "object" && !Array.isArray(v) ? flat(v, `${prefix}${k}.`) : [[`${prefix}${k}`, v]]));
  const entries = Array.isArray(s.terrain)
    ? s.terrain.filter((t) => t && typeof t === "object").map((t, i) => [String(t.name ?? i), Object.fromEntries(flat(t).filter(([k]) => k !== "name"))])
    : Object.entries(s.terrain || {}).map(([name, st]) => [name, Object.fromEntries(flat(st))]);
  const keys = [...new Set(entries.flatMap(([, st]) => Object.keys(st)))];
  const cell = (v) => (typeof v === "number" ? num(v, Number.isInteger(v) ? 0 : 4) : v ?? "—");
  return h(
    "section",
    { class: "card", "data-testid": "terrain-summary" },
    h("h2", {}, `Terrain and traction: ${run.terrain || "hard"}`),
    s.traction_limited_s === undefined ? null : h("p", {}, `Traction limited (a side above 95 % of its ceiling): ${num(s.traction_limited_s, 2)} s`),
    entries.length ? table(["", ...entries.map(([name]) => name)], keys.map((k) => [k, ...entries.map(([, st]) => cell(st[k]))]), { "data-testid": "terrain-table" }) : null,
  );
}

/** The steering summary of a run that turns (nothing for one that does not). */
function steeringCard(st) {
  if (!st || !st.turning_samples) return null;
  const deg = (rad) => (rad === null || rad === undefined ? null : (rad * 180) / Math.PI);
  return h(
    "section",
    { class: "card", "data-testid": "steering-summary" },
    h("h2", {}, "Steering (skid-steer turns)"),
    table(
      ["Quantity", "Value"],
      [
        ["turning samples", num(st.turning_samples, 0)],
        ["mean yaw rate", `${num(st.mean_yaw_rate_rad_s, 4)} rad/s (${num(deg(st.mean_yaw_rate_rad_s), 2)} °/s)`],
        ["mean turning radius (measured)", `${num(st.mean_turning_radius_m, 1)} m`],
        ["mean turning radius (target)", `${num(st.mean_target_radius_m, 1)} m`],
        ["peak outer-track torque", `${num(st.peak_outer_torque_nm, 1)} N·m`],
        ["peak inner-track torque", `${num(st.peak_inner_torque_nm, 1)} N·m`],
      ],
      { "data-testid": "steering-table" },
    ),
  );
}

/** The window table per side (Table 3 style, each side's reference and actual load). */
function perSideWindows(ws) {
  if (!ws || !(ws.left?.length || ws.right?.length)) return null;
  const left = ws.left || [];
  const right = ws.right || [];
  return h(
    "section",
    { class: "card" },
    h("h2", {}, "Window table per side"),
    h(
      "div",
      { class: "table-wrap" },
      table(
        ["Time range (s)", "Slope", "Left ref. / act. (N·m)", "Left error", "Right ref. / act. (N·m)", "Right error"],
        left.map((w, i) => {
          const r = right[i] || {};
          return [
            `${num(w.start_s, 0)}–${num(w.end_s, 0)}`,
            `${num(w.slope_deg, 1)}°`,
            `${num(w.reference_load_nm, 1)} / ${num(w.actual_load_nm, 1)}`,
            `${num(w.error_pct, 2)} %`,
            `${num(r.reference_load_nm, 1)} / ${num(r.actual_load_nm, 1)}`,
            `${num(r.error_pct, 2)} %`,
          ];
        }),
        { "data-testid": "window-side-table" },
      ),
    ),
  );
}

/** What an open-loop experiment's run is (identification or a verification check), and where its result is. */
function experimentCard(run) {
  return h(
    "section",
    { class: "card", "data-testid": "report-experiment" },
    h("h2", {}, `Open-loop experiment: ${run.open_loop}`),
    h(
      "p",
      {},
      "The dynamometers were commanded the experiment's torque schedule open loop, the test object's drives at 0 N·m. " +
        "The load reference, μ, speed tracking and model validation do not apply to it; its record (command, reported torque, speed) is what the identification fits, or the verification check measures.",
    ),
    run.bench ? h("p", {}, h("a", { href: `/benches/${encodeURIComponent(run.bench)}` }, `Identification and verification of bench ${run.bench}`)) : null,
  );
}

/** The validation is computed in the background after the run: look again a few times. */
function waitValidation(runId, el, draw, tries = 15) {
  setTimeout(async () => {
    if (!el.isConnected) return;
    try {
      const doc = await get(`/api/runs/${runId}`);
      if (doc.validation) {
        draw(doc.validation);
        return;
      }
    } catch {
      // try again
    }
    if (tries > 1) waitValidation(runId, el, draw, tries - 1);
  }, 2000);
}

function describeEvent(ev) {
  const d = ev.data || {};
  if (ev.kind === "alarm") return `alarm ${d.level}: ${d.quantity} ${num(d.value, 2)} (threshold ${num(d.threshold, 2)})`;
  if (ev.kind === "end") return `end: ${d.status}${d.reason ? ` (${d.reason})` : ""}${d.detail ? ` — ${d.detail}` : ""}`;
  if (ev.kind === "state") return `state ${d.state}${d.reason ? ` (${d.reason})` : ""}${d.detail ? ` — ${d.detail}` : ""}`;
  return `${ev.kind} ${JSON.stringify(d)}`;
}
