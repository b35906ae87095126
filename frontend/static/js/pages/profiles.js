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
    ["frontal_area_m2", "Frontal area", "m²", "not needed with coastdown A, B, C"],
    ["drag_coefficient", "Drag coefficient", "", "not needed with coastdown A, B, C"],
    ["air_density_kg_m3", "Air density", "kg/m³", "not needed with coastdown A, B, C"],
    ["rolling_resistance", "Rolling resistance", "", "0 to 1; not needed with coastdown A, B, C"],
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
// The road load's physical parameters: a profile with coastdown coefficients (ROAD_LOAD)
// may leave them out (the server says which are missing when it has neither).
const PHYSICAL_ROAD_LOAD = new Set(["frontal_area_m2", "drag_coefficient", "air_density_kg_m3", "rolling_resistance"]);
// Skid steering (docs/physics.md §16): optional; all four empty leaves the section out
// (the vehicle drives straight), an empty yaw inertia takes the documented default.
const STEERING = [
  ["steering.track_contact_length_m", "Contact length L", "m", "each track on the ground"],
  ["steering.tread_m", "Tread B", "m", "between the tracks' centre lines"],
  ["steering.lateral_resistance_max", "Lateral μ_max", "", "max. lateral resistance, 0 < μ_max ≤ 1.5"],
  ["steering.yaw_inertia_kg_m2", "Yaw inertia I_z", "kg·m²", "empty: default m((1.6 L)² + B²)/12"],
];

// Road load from a coastdown (docs/physics.md §2.5): optional; all three empty leaves the
// section out and the road load comes from the physical parameters above.
const ROAD_LOAD = [
  ["road_load.a_n", "Coastdown A", "N", "F = A + B v + C v², instead of f and C_D A"],
  ["road_load.b_n_s_m", "Coastdown B", "N·s/m", ""],
  ["road_load.c_n_s2_m2", "Coastdown C", "N·s²/m²", ""],
];

// The tracks' contact patch (docs/physics.md §18): optional, needed on a soft terrain; both
// empty leaves the section out.
const TRACKS = [
  ["tracks.width_m", "Track width b", "m", "each track; needed on a soft terrain"],
  ["tracks.contact_length_m", "Contact length l", "m", "on the ground; equals the steering contact length L if both are given"],
];
// The optional sections: when every field the form shows of one is empty, it is left out.
const OPTIONAL = { steering: STEERING, road_load: ROAD_LOAD, tracks: TRACKS };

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
  const makeInput = (path, required) => {
    const isName = path === "name";
    const input = h("input", {
      id: `p-${path.replace(".", "-")}`,
      name: path,
      type: isName ? "text" : "number",
      step: path.endsWith("count_per_side") ? "1" : "any",
      inputmode: isName ? "text" : "decimal",
      value: getPath(base, path) ?? "",
      readonly: !editable,
      required,
    });
    inputs[path] = input;
    return input;
  };
  const highSpeed = h("input", {
    type: "checkbox",
    name: "steering.high_speed_correction",
    id: "p-steering-high_speed_correction",
    checked: Boolean(getPath(base, "steering.high_speed_correction")),
    disabled: !editable,
  });
  const steeringSet = h(
    "fieldset",
    { class: "steering", "data-testid": "steering-fields" },
    h("legend", {}, "Steering (optional)"),
    h("p", { class: "hint" }, "Skid steering for cycles with a path curvature. Leave all empty for a vehicle that drives straight only."),
    h("div", { class: "fields" }, STEERING.map(([path, label, unit, hint]) => field(label, makeInput(path, false), { path, unit, hint }))),
    h(
      "label",
      { class: "check" },
      highSpeed,
      " High-speed correction (Wong): the turning moment shrinks as the turning centre moves forward in fast turns",
    ),
  );
  const fieldsets = FIELDS.map(([legend, fields]) =>
    h(
      "fieldset",
      {},
      h("legend", {}, legend),
      h(
        "div",
        { class: "fields" },
        fields.map(([path, label, unit, hint]) => field(label, makeInput(path, !PHYSICAL_ROAD_LOAD.has(path)), { path, unit, hint })),
      ),
    ),
  );
  fieldsets.push(steeringSet);
  fieldsets.push(
    h(
      "fieldset",
      { class: "tracks", "data-testid": "tracks-fields" },
      h("legend", {}, "Tracks (optional)"),
      h("p", { class: "hint" }, "The tracks' contact patch, for runs on a soft terrain (sand, clay, snow). Leave both empty for a vehicle that runs on hard ground only."),
      h("div", { class: "fields" }, TRACKS.map(([path, label, unit, hint]) => field(label, makeInput(path, false), { path, unit, hint }))),
    ),
  );
  fieldsets.push(
    h(
      "fieldset",
      { class: "road-load", "data-testid": "road-load-fields" },
      h("legend", {}, "Road load from a coastdown (optional)"),
      h("p", { class: "hint" }, "Coefficients of a recorded coastdown (ddtv coastdown-fit). Leave all empty to use the rolling resistance and drag above."),
      h("div", { class: "fields" }, ROAD_LOAD.map(([path, label, unit, hint]) => field(label, makeInput(path, false), { path, unit, hint }))),
    ),
  );
  const totalEl = h("p", { class: "eri-total", "data-testid": "eri-total", "aria-live": "polite" });
  const chartEl = h("div", { class: "plot plot-eri", "data-testid": "eri-chart" });
  const eriError = h("p", { class: "muted", "data-testid": "eri-state" });
  const steeringEl = h("div", { class: "steering-eri", "data-testid": "steering-eri", "aria-live": "polite" });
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
    steeringEl,
  );

  const doc = () => {
    // what the form does not show (a section or field it has no input for) is kept as the
    // profile has it, so a save never drops it
    const out = structuredClone(base);
    for (const [path, input] of Object.entries(inputs)) {
      let value = input.value;
      if (path !== "name") value = value.trim() === "" ? null : Number(value);
      setPath(out, path, value);
    }
    // an optional section with none of its values given is left out (an empty yaw inertia
    // alone is the default)
    for (const [section, rows] of Object.entries(OPTIONAL)) {
      if (rows.every(([path]) => getPath(out, path) === null)) delete out[section];
    }
    if (out.steering) out.steering.high_speed_correction = highSpeed.checked;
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
      drawSteering(steeringEl, eri, inputs["steering.yaw_inertia_kg_m2"].value.trim() === "");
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
      // a saved version's ERI has no steering part: the breakdown is asked for as well
      if (profile) drawEri(chartEl, totalEl, profile.eri);
      updateEri();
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

/** The 2 x 2 steering inertia at the drive wheels (docs/physics.md §16.1) and I_z. */
function drawSteering(el, eri, yawDefault) {
  if (eri.steering_own === undefined) {
    mount(el, h("p", { class: "muted", "data-testid": "steering-none" }, "No steering section: the vehicle drives straight only (one inertia per side, above)."));
    return;
  }
  const cell = (v, key) => h("td", { "data-key": key }, num(v, 1));
  mount(
    el,
    h("h3", {}, "Steering inertia (2 × 2, kg·m²)"),
    h("p", { class: "hint" }, "T = J ω̇ with ω = (ω_l, ω_r): own J_ll = J_rr on the diagonal, cross J_lr off it."),
    h(
      "table",
      { class: "data compact matrix", "data-testid": "steering-matrix" },
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, ""), h("th", { scope: "col" }, "left"), h("th", { scope: "col" }, "right"))),
      h(
        "tbody",
        {},
        h("tr", {}, h("th", { scope: "row" }, "left"), cell(eri.steering_own, "steering_own"), cell(eri.steering_cross, "steering_cross")),
        h("tr", {}, h("th", { scope: "row" }, "right"), cell(eri.steering_cross, "steering_cross"), cell(eri.steering_own, "steering_own")),
      ),
    ),
    h("p", { "data-testid": "yaw-inertia" }, `Yaw inertia I_z ${num(eri.yaw_inertia, 0)} kg·m²`, yawDefault ? h("span", { class: "muted" }, " (the default m((1.6 L)² + B²)/12)") : null),
  );
}
