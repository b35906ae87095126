// Driving cycles: the list, a preview plot (target speed and slope over time; the x-y path
// of a cycle that turns), CSV upload
// with the server's validation errors shown next to the field.

import { api, del, get } from "../api.js";
import { duration, field, h, mount, num, toast, when } from "../dom.js";
import { onSubmit } from "../errors.js";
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
        h("thead", {}, h("tr", {}, ["Cycle", "Kind", "Duration", "Samples", "Added", ""].map((c) => h("th", { scope: "col" }, c)))),
        h(
          "tbody",
          {},
          cycles.map((c) =>
            h(
              "tr",
              { "data-cycle": c.name },
              h("td", {}, c.name, c.builtin ? h("span", { class: "muted" }, " (built-in)") : null, c.description ? h("div", { class: "hint" }, c.description) : null),
              h("td", {}, c.kind),
              h("td", {}, duration(c.duration_s)),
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

  main.append(
    h("h1", {}, "Driving cycles"),
    h(
      "div",
      { class: "grid2" },
      h("section", { class: "card" }, h("h2", {}, "Cycles"), listEl),
      h("section", { class: "card" }, titleEl, infoEl, plotEl, pathBox),
    ),
    can("operator")
      ? uploadForm(async (created) => {
          cycles = await get("/api/cycles");
          drawList();
          await preview(cycles.find((c) => c.id === created.id) || created);
        })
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
    { class: "card", "aria-labelledby": "upload-title", novalidate: true },
    h("h2", { id: "upload-title" }, "Upload a cycle"),
    h("p", { class: "hint" }, "CSV with a header: t_s, slope_deg, v_target_kmh (speed cycle, optionally curvature_1_m: signed path curvature in 1/m, + = left) or t_s, slope_deg, T_d_l_Nm, T_d_r_Nm (drive-torque replay), at the bench's sample time."),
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
