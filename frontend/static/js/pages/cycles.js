// Driving cycles and courses: the list, a preview plot (target speed and slope over time; the
// x-y path of a cycle that turns; a course's elevation and grade against distance, its
// terrain sections shaded), CSV upload and GPS route (GPX) upload, with the server's
// validation errors shown next to the field.

import { api, del, get } from "../api.js";
import { duration, field, h, mount, num, toast, when } from "../dom.js";
import { onSubmit } from "../errors.js";
import { terrainSelect, select } from "../controls.js";
import { COLORS, draw, layout, line, pathFigure, plot, purge } from "../plots.js";
import { params, setParams } from "../router.js";
import { can } from "../store.js";

export async function render(main) {
  let cycles = await get("/api/cycles");
  const listEl = h("div", { class: "table-wrap" });
  const titleEl = h("h2", {}, "Preview");
  const plotEl = h("div", { class: "plot", "data-testid": "cycle-preview" });
  const infoEl = h("p", { class: "muted" });
  const pathEl = h("div", { class: "plot plot-path", "data-testid": "cycle-path", role: "img", "aria-label": "Path of the cycle in the plane, from its target speed and curvature" });
  const pathNote = h("p", { class: "hint", "data-testid": "cycle-path-note" });
  const pathBox = h("div", { class: "cycle-path", hidden: true }, h("h3", {}, "Path (x-y, equal scale)"), pathNote, pathEl);

  const preview = async (c) => {
    setParams({ id: c.id });
    mount(titleEl, `Preview: ${c.name}`);
    infoEl.textContent = c.description || "";
    if (c.kind === "course") {
      pathBox.hidden = true;
      purge(pathEl);
      await drawCourse(plotEl, infoEl, await get(`/api/cycles/${c.id}/course?points=2000`), c);
      return;
    }
    plotEl.dataset.kind = "cycle";
    const doc = await get(`/api/cycles/${c.id}/preview?points=1000`);
    const data = [];
    if (doc.v_target_kmh) data.push(line("target speed", doc.t_s, doc.v_target_kmh, COLORS.left));
    if (doc.T_d_l_Nm) {
      data.push(line("drive torque left", doc.t_s, doc.T_d_l_Nm, COLORS.left));
      data.push(line("drive torque right", doc.t_s, doc.T_d_r_Nm, COLORS.right));
    }
    data.push(line("slope", doc.t_s, doc.slope_deg, COLORS.slope, { yaxis: "y2", line: { color: COLORS.slope, width: 1.6, shape: "hv" } }));
    const lay = layout("", doc.v_target_kmh ? "target speed (km/h)" : "drive torque (N·m)", {
      margin: { l: 64, r: 64, t: 30, b: 44 },
    });
    lay.yaxis2 = { title: { text: "slope (°)" }, overlaying: "y", side: "right", showgrid: false, rangemode: "tozero" };
    await plot(plotEl, data, lay);
    await drawPath(doc);
  };

  // a cycle with a path curvature: where the vehicle goes (heading psi' = v kappa)
  const drawPath = async (doc) => {
    const kappa = doc.curvature_1_m;
    const turns = doc.v_target_kmh && kappa && kappa.some((k) => k !== null && k !== 0);
    pathBox.hidden = !turns;
    pathEl.dataset.drawn = "false";
    if (!turns) {
      purge(pathEl);
      return;
    }
    const fig = pathFigure(doc.t_s, doc.v_target_kmh, kappa);
    const p = fig.path;
    const turned = (p.psi.at(-1) * 180) / Math.PI;
    const kMax = Math.max(...kappa.map((k) => Math.abs(k ?? 0)));
    pathNote.textContent =
      `From target speed and curvature (+ = left). Heading change ${num(turned, 0)}°, ` +
      `end at x ${num(p.x.at(-1), 0)} m, y ${num(p.y.at(-1), 0)} m; tightest radius ${num(1 / kMax, 1)} m.`;
    await draw(pathEl, fig);
    pathEl.dataset.drawn = "true";
  };

  const drawList = () =>
    mount(
      listEl,
      h(
        "table",
        { class: "data", "data-testid": "cycle-list" },
        h("thead", {}, h("tr", {}, ["Cycle", "Kind", "Duration", "Samples / rows", "Added", ""].map((c) => h("th", { scope: "col" }, c)))),
        h(
          "tbody",
          {},
          cycles.map((c) =>
            h(
              "tr",
              { "data-cycle": c.name },
              h("td", {}, c.name, c.builtin ? h("span", { class: "muted" }, " (built-in)") : null, c.description ? h("div", { class: "hint" }, c.description) : null),
              h("td", {}, c.kind),
              h("td", {}, c.kind === "course" ? ["≈ ", duration(c.duration_s)] : duration(c.duration_s)),
              h("td", {}, num(c.n_samples, 0)),
              h("td", {}, when(c.created_at)),
              h(
                "td",
                {},
                h(
                  "div",
                  { class: "actions" },
                  h("button", { type: "button", class: "secondary small", onclick: () => preview(c) }, "Preview"),
                h("a", { class: "button secondary small", href: `/api/cycles/${c.id}/cycle.csv`, download: `${c.name}.csv` }, "CSV"),
                can("operator") && !c.builtin
                  ? h("button", { type: "button", class: "danger small", onclick: () => remove(c) }, "Delete")
                  : null,
                ),
              ),
            ),
          ),
        ),
      ),
    );

  const remove = async (c) => {
    if (!confirm(`Delete cycle ${c.name}?`)) return;
    try {
      await del(`/api/cycles/${c.id}`);
      cycles = await get("/api/cycles");
      drawList();
    } catch (err) {
      toast(err.message, "error");
    }
  };

  const uploaded = async (created) => {
    cycles = await get("/api/cycles");
    drawList();
    await preview(cycles.find((c) => c.id === created.id) || created);
  };
  main.append(
    h("h1", {}, "Driving cycles"),
    h(
      "div",
      { class: "grid2" },
      h("section", { class: "card" }, h("h2", {}, "Cycles"), listEl),
      h("section", { class: "card" }, titleEl, infoEl, plotEl, pathBox),
    ),
    can("operator")
      ? h(
          "div",
          { class: "grid2" },
          uploadForm(uploaded),
          gpxForm(uploaded, await get("/api/terrains")),
        )
      : null,
  );
  drawList();
  const want = params().get("id");
  const first = cycles.find((c) => String(c.id) === want) || cycles[0];
  if (first) await preview(first);
  return () => {
    purge(plotEl);
    purge(pathEl);
  };
}

function uploadForm(onDone) {
  const name = h("input", { name: "name", required: true, pattern: "[A-Za-z0-9][A-Za-z0-9 ._()+\\-]*", maxlength: 128 });
  const description = h("input", { name: "description", maxlength: 2000 });
  const file = h("input", { name: "file", type: "file", accept: ".csv,text/csv", required: true });
  const submit = h("button", { type: "submit" }, "Upload");
  const form = h(
    "form",
    { class: "card", id: "cycle-upload", "aria-labelledby": "upload-title", novalidate: true },
    h("h2", { id: "upload-title" }, "Upload a cycle"),
    h("p", { class: "hint" }, "CSV with a header: t_s, slope_deg, v_target_kmh (speed cycle, optionally curvature_1_m: signed path curvature in 1/m, + = left) or t_s, slope_deg, T_d_l_Nm, T_d_r_Nm (drive-torque replay), at the bench's sample time. A course by distance: s_m, slope_deg, v_target_kmh, optionally curvature_1_m, optionally terrain (a built-in or uploaded terrain's name per row)."),
    h("div", { class: "fields" }, field("Name", name, { path: "name" }), field("Description", description, { path: "description" }), field("CSV file", file, { path: "file" })),
    h("p", { class: "form-error", hidden: true }),
    h("div", { class: "actions" }, submit),
  );
  file.addEventListener("change", () => {
    if (!name.value && file.files[0]) name.value = file.files[0].name.replace(/\.csv$/i, "").replace(/[^A-Za-z0-9 ._()+-]/g, "-");
  });
  onSubmit(form, submit, async () => {
    const body = new FormData();
    body.set("name", name.value);
    body.set("description", description.value);
    if (file.files[0]) body.set("file", file.files[0]);
    const created = await api("POST", "/api/cycles", body);
    toast(`Cycle ${created.name} uploaded (${created.n_samples} samples, ${duration(created.duration_s)}).`, "info");
    form.reset();
    await onDone(created);
  });
  return form;
}

/** A course against distance: elevation (top, its terrain sections shaded and named) and
 * grade with the target speed (bottom), on one shared distance axis. */
async function drawCourse(plotEl, infoEl, doc, c) {
  const shades = ["rgba(0, 96, 168, 0.07)", "rgba(196, 78, 0, 0.09)", "rgba(0, 128, 90, 0.09)", "rgba(122, 62, 157, 0.09)", "rgba(138, 109, 0, 0.1)"];
  const soils = [...new Set(doc.sections.map((s) => s.terrain))];
  const shapes = doc.sections
    .filter((s) => s.terrain !== "hard")
    .map((s) => ({ type: "rect", xref: "x", yref: "paper", x0: s.s_from_m, x1: s.s_to_m, y0: 0, y1: 1, fillcolor: shades[soils.indexOf(s.terrain) % shades.length], line: { width: 0 }, layer: "below" }));
  const annotations = doc.sections.map((s) => ({ xref: "x", yref: "paper", x: (s.s_from_m + s.s_to_m) / 2, y: 1, yanchor: "bottom", text: s.terrain, showarrow: false, font: { size: 11 } }));
  const terrainAt = doc.terrain.map((t) => `terrain ${t}`);
  const data = [
    line("elevation", doc.s_m, doc.elevation_m, COLORS.actual, { text: terrainAt, hovertemplate: "%{y:.1f} m (%{text})<extra>elevation</extra>" }),
    line("grade", doc.s_m, doc.grade_pct, COLORS.slope, { yaxis: "y2" }),
    line("target speed", doc.s_m, doc.v_target_kmh, COLORS.target, { yaxis: "y3", line: { color: COLORS.target, width: 1.2, dash: "dot" } }),
  ];
  const lay = layout("", "elevation (m)", {
    margin: { l: 64, r: 64, t: 30, b: 44 },
    xaxis: { title: { text: "distance s (m)" } },
    yaxis: { domain: [0.45, 1] },
    shapes,
    annotations,
  });
  lay.yaxis2 = { title: { text: "grade (%)" }, domain: [0, 0.38], anchor: "x", gridcolor: "#e3e6ea", zerolinecolor: "#c5cad1" };
  lay.yaxis3 = { title: { text: "target (km/h)" }, overlaying: "y2", side: "right", showgrid: false, rangemode: "tozero" };
  infoEl.textContent = `${c.description ? `${c.description}. ` : ""}Course of ${num(doc.length_m, 0)} m, ${num(doc.rows, 0)} rows, climbs ${num(Math.max(...doc.elevation_m) - Math.min(...doc.elevation_m), 1)} m; grade ${num(Math.min(...doc.grade_pct), 1)} to ${num(Math.max(...doc.grade_pct), 1)} %; ${duration(doc.nominal_duration_s)} at its target speed. Terrains: ${soils.join(", ")}.`;
  plotEl.dataset.kind = "course";
  plotEl.dataset.sections = String(doc.sections.length);
  await plot(plotEl, data, lay);
}

function gpxForm(onDone, terrains) {
  const name = h("input", { name: "name", required: true, pattern: "[A-Za-z0-9][A-Za-z0-9 ._()+\\-]*", maxlength: 128 });
  const description = h("input", { name: "description", maxlength: 2000 });
  const file = h("input", { name: "file", type: "file", accept: ".gpx,application/gpx+xml,application/xml", required: true });
  const smooth = h("input", { name: "smooth_m", type: "number", min: 2, step: "any", value: 100 });
  const speedMode = select([["constant", "constant speed"], ["time", "from the timestamps"]], "constant", { name: "speed_mode" });
  const speed = h("input", { name: "v_kmh", type: "number", min: 0.1, max: 150, step: "any", value: 20 });
  const terrain = terrainSelect(terrains, "hard", { id: "gpx-terrain" });
  speedMode.addEventListener("change", () => {
    speed.disabled = speedMode.value === "time";
  });
  const submit = h("button", { type: "submit" }, "Upload route");
  const form = h(
    "form",
    { class: "card", id: "gpx-upload", "aria-labelledby": "gpx-title", novalidate: true },
    h("h2", { id: "gpx-title" }, "Upload a GPS route (GPX)"),
    h("p", { class: "hint" }, "Made a course by distance as ddtv course from-gpx makes it: distance from the points' geodesic steps, elevation resampled every metre and smoothed over the window before the grade is taken, the speed constant or from the timestamps. The GPX itself is not kept."),
    h(
      "div",
      { class: "fields" },
      field("Name", name, { path: "name" }),
      field("Description", description, { path: "description" }),
      field("GPX file", file, { path: "file" }),
      field("Smoothing window", smooth, { path: "smooth_m", unit: "m" }),
      field("Target speed", speedMode, { path: "speed_from_time" }),
      field("Constant speed", speed, { path: "v_kmh", unit: "km/h" }),
      field("Terrain", terrain, { path: "terrain", hint: "of every row" }),
    ),
    h("p", { class: "form-error", hidden: true }),
    h("div", { class: "actions" }, submit),
  );
  file.addEventListener("change", () => {
    if (!name.value && file.files[0]) name.value = file.files[0].name.replace(/\.gpx$/i, "").replace(/[^A-Za-z0-9 ._()+-]/g, "-");
  });
  onSubmit(form, submit, async () => {
    const body = new FormData();
    body.set("name", name.value);
    body.set("description", description.value);
    body.set("smooth_m", smooth.value);
    body.set("terrain", terrain.value);
    if (speedMode.value === "time") body.set("speed_from_time", "true");
    else body.set("v_kmh", speed.value);
    if (file.files[0]) body.set("file", file.files[0]);
    const created = await api("POST", "/api/cycles/gpx", body);
    toast(`Course ${created.name} made of the route (${created.n_samples} rows, ${duration(created.duration_s)} at its target speed).`, "info");
    form.reset();
    speed.disabled = false;
    await onDone(created);
  });
  return form;
}
