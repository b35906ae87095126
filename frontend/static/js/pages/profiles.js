// Vehicle profiles: list, create, edit (a new version), with the server's validation messages
// next to each field and the ERI breakdown (eqs. 4-13) updating as you type.

import { ApiError, del, get, post, put } from "../api.js";
import { debounce, field, h, mount, num, toast, when } from "../dom.js";
import { clearErrors, onSubmit, showErrors } from "../errors.js";
import { layout, plot, purge } from "../plots.js";
import { params, setParams } from "../router.js";
import { can } from "../store.js";

// [path, label, unit, hint]
const FIELDS = [
  ["Vehicle", [
    ["name", "Name", "", ""],
    ["mass_kg", "Mass", "kg", "whole vehicle, both tracks included"],
    ["drive_wheel_radius_m", "Drive-wheel radius", "m", ""],
    ["frontal_area_m2", "Frontal area", "m²", ""],
    ["drag_coefficient", "Drag coefficient", "", ""],
    ["air_density_kg_m3", "Air density", "kg/m³", ""],
    ["rolling_resistance", "Rolling resistance", "", "0 to 1"],
    ["approach_angle_deg", "Approach angle", "°", "between 0 and 90"],
    ["departure_angle_deg", "Departure angle", "°", "between 0 and 90"],
    ["wheel_reducer_ratio", "Wheel reducer ratio", "", ""],
  ]],
  ["Track runs (per side)", [
    ["track.front_kg", "Front run", "kg", ""],
    ["track.upper_kg", "Upper run", "kg", ""],
    ["track.rear_kg", "Rear run", "kg", ""],
    ["track.lower_kg", "Lower run", "kg", ""],
  ]],
  ["Road wheels (per side)", [
    ["roadwheels.count_per_side", "Count per side", "", "0 to 20"],
    ["roadwheels.mass_kg", "Mass of one", "kg", ""],
    ["roadwheels.outer_radius_m", "Outer radius r1", "m", ""],
    ["roadwheels.inner_radius_m", "Inner radius r2", "m", "smaller than r1"],
  ]],
];

export async function render(main) {
  let profiles = await get("/api/profiles");
  const listEl = h("div", { class: "table-wrap" });
  const formEl = h("div", {});
  const eriEl = h("div", {});
  const newButton = h("button", { type: "button" }, "New profile");
  let editor = null;

  const open = (profile) => {
    if (editor) editor.destroy();
    editor = profileEditor(profile, profiles, async (saved) => {
      profiles = await get("/api/profiles");
      drawList();
      open(profiles.find((p) => p.id === saved.id) || null);
    });
    mount(formEl, editor.form);
    mount(eriEl, editor.eri);
    editor.start();
    setParams({ id: profile ? profile.id : "new" });
  };
  const drawList = () =>
    mount(
      listEl,
      h(
        "table",
        { class: "data list-table", "data-testid": "profile-list" },
        h("thead", {}, h("tr", {}, ["Profile", "Version", "Mass", "Total ERI", ""].map((c) => h("th", { scope: "col" }, c)))),
        h(
          "tbody",
          {},
          profiles.map((p) =>
            h(
              "tr",
              { "data-profile": p.name },
              h("td", {}, p.name, p.builtin ? h("span", { class: "muted" }, " (built-in)") : null),
              h("td", {}, `v${p.version}`),
              h("td", {}, `${num(p.data.mass_kg, 0)} kg`),
              h("td", {}, `${num(p.eri.total, 1)} kg·m²`),
              h("td", {}, h("button", { type: "button", class: "secondary small", onclick: () => open(p) }, can("operator") ? "Edit" : "View")),
            ),
          ),
        ),
      ),
    );
  newButton.addEventListener("click", () => open(null));
  main.append(
    h("div", { class: "page-head" }, h("h1", {}, "Vehicle profiles"), can("operator") ? h("div", { class: "actions" }, newButton) : null),
    h("div", { class: "split" }, h("div", {}, h("section", { class: "card" }, h("h2", {}, "Profiles"), listEl), eriEl), formEl),
  );
  drawList();
  const want = params().get("id");
  if (want === "new" && can("operator")) open(null);
  else open(profiles.find((p) => String(p.id) === want) || profiles[0] || null);
  return () => editor && editor.destroy();
}

function getPath(doc, path) {
  return path.split(".").reduce((o, k) => (o == null ? undefined : o[k]), doc);
}

function setPath(doc, path, value) {
  const parts = path.split(".");
  let o = doc;
  for (const k of parts.slice(0, -1)) o = o[k] ??= {};
  o[parts.at(-1)] = value;
}

function profileEditor(profile, profiles, onSaved) {
  const editable = can("operator");
  const base = profile ? profile.data : { ...(profiles[0]?.data || {}), name: "" };
  const inputs = {};
  const fieldsets = FIELDS.map(([legend, fields]) =>
    h(
      "fieldset",
      {},
      h("legend", {}, legend),
      h(
        "div",
        { class: "fields" },
        fields.map(([path, label, unit, hint]) => {
          const isName = path === "name";
          const input = h("input", {
            id: `p-${path.replace(".", "-")}`,
            name: path,
            type: isName ? "text" : "number",
            step: path.endsWith("count_per_side") ? "1" : "any",
            inputmode: isName ? "text" : "decimal",
            value: getPath(base, path) ?? "",
            readonly: !editable,
            required: true,
          });
          inputs[path] = input;
          return field(label, input, { path, unit, hint });
        }),
      ),
    ),
  );
  const totalEl = h("p", { class: "eri-total", "data-testid": "eri-total", "aria-live": "polite" });
  const chartEl = h("div", { class: "plot plot-eri", "data-testid": "eri-chart" });
  const eriError = h("p", { class: "muted", "data-testid": "eri-state" });
  const submit = h("button", { type: "submit" }, profile ? `Save as version ${profile.version + 1}` : "Create profile");
  const remove = h("button", { type: "button", class: "danger" }, "Delete");
  const form = h(
    "form",
    { class: "card profile-form", novalidate: true, "aria-labelledby": "profile-title" },
    h("h2", { id: "profile-title" }, profile ? `${profile.name} (version ${profile.version}, ${when(profile.updated_at)})` : "New profile"),
    fieldsets,
    h("p", { class: "form-error", hidden: true }),
    editable ? h("div", { class: "actions" }, submit, profile && !profile.builtin ? remove : null) : h("p", { class: "muted" }, "Viewers can look but not edit."),
  );
  const eriCard = h(
    "section",
    { class: "card", "aria-labelledby": "eri-title" },
    h("h2", { id: "eri-title" }, "Equivalent rotational inertia at the drive wheels"),
    totalEl,
    eriError,
    chartEl,
  );

  const doc = () => {
    const out = {};
    for (const [path, input] of Object.entries(inputs)) {
      let value = input.value;
      if (path !== "name") value = value.trim() === "" ? null : Number(value);
      setPath(out, path, value);
    }
    return out;
  };

  let seq = 0;
  const updateEri = async () => {
    const mine = ++seq;
    const body = doc();
    if (!body.name) body.name = "preview";
    try {
      const eri = await post("/api/eri", body);
      if (mine !== seq) return;
      clearErrors(form);
      drawEri(chartEl, totalEl, eri);
      eriError.textContent = "Updated as you type (POST /api/eri, nothing saved).";
      chartEl.dataset.stale = "false";
    } catch (err) {
      if (mine !== seq) return;
      if (err instanceof ApiError && err.status === 422) {
        showErrors(form, err);
        eriError.textContent = "Fix the marked fields to update the breakdown.";
        chartEl.dataset.stale = "true";
      } else {
        eriError.textContent = `ERI not updated: ${err.message}`;
      }
    }
  };
  const onInput = debounce(updateEri, 300);
  form.addEventListener("input", onInput);

  onSubmit(form, submit, async () => {
    onInput.cancel();
    const saved = profile ? await put(`/api/profiles/${profile.id}`, doc()) : await post("/api/profiles", doc());
    toast(`Profile ${saved.name} saved (version ${saved.version}).`, "info");
    onSaved(saved);
  });
  remove.addEventListener("click", async () => {
    if (!confirm(`Delete profile ${profile.name}? Runs that used it keep their version.`)) return;
    try {
      await del(`/api/profiles/${profile.id}`);
      toast(`Profile ${profile.name} deleted.`, "info");
      onSaved({ id: null });
    } catch (err) {
      showErrors(form, err);
    }
  });

  return {
    form,
    eri: eriCard,
    start() {
      if (profile) drawEri(chartEl, totalEl, profile.eri);
      else updateEri();
    },
    destroy() {
      onInput.cancel();
      purge(chartEl);
    },
  };
}

/** Body, the four track runs (both sides) and the road wheels (both sides), eq. (13). */
function drawEri(el, totalEl, eri) {
  mount(totalEl, `Total ${num(eri.total, 1)} kg·m²`, h("span", { class: "muted" }, ` · per side ${num(eri.side, 1)} kg·m²`));
  const parts = [
    ["Body", eri.body],
    ["Track front run (×2)", 2 * eri.track_front],
    ["Track upper run (×2)", 2 * eri.track_upper],
    ["Track rear run (×2)", 2 * eri.track_rear],
    ["Track lower run (×2)", 2 * eri.track_lower],
    ["Road wheels (×2)", 2 * eri.roadwheels_side],
  ];
  const colors = ["#1a56a6", "#00805a", "#2f9e75", "#5fb893", "#93d1b6", "#c44e00"];
  const data = [
    {
      type: "bar",
      orientation: "h",
      x: parts.map((p) => p[1]),
      y: parts.map((p) => p[0]),
      marker: { color: colors },
      text: parts.map((p) => `${num(p[1], 1)} (${num((100 * p[1]) / eri.total, 1)} %)`),
      textposition: "auto",
      hovertemplate: "%{y}: %{x:.1f} kg·m²<extra></extra>",
    },
  ];
  const lay = layout("", "", {
    margin: { l: 170, r: 20, t: 10, b: 44 },
    xaxis: { title: { text: "J (kg·m²)" }, rangemode: "tozero" },
    yaxis: { autorange: "reversed", title: { text: "" } },
    showlegend: false,
    hovermode: "closest",
  });
  plot(el, data, lay);
}
