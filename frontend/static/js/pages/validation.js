// Model validation (Section 6.2, Figs. 14-15): a run's measured drive torques replayed
// through the bench model, simulated vs measured speed per side; and uploads of recorded data.

import { api, get, query } from "../api.js";
import { field, h, mount, num, share, when } from "../dom.js";
import { benchParameters, nameOptions, select } from "../controls.js";
import { onSubmit } from "../errors.js";
import { COLORS, layout, line, plot, purge } from "../plots.js";
import { params, setParams } from "../router.js";
import { can } from "../store.js";

export async function render(main) {
  const [runs, profiles, recordings] = await Promise.all([
    get(`/api/runs${query({ limit: 100, state: "completed" })}`),
    get("/api/profiles"),
    get("/api/recordings"),
  ]);
  const left = h("div", { class: "plot", "data-testid": "validation-left" });
  const right = h("div", { class: "plot", "data-testid": "validation-right" });
  const title = h("h2", {}, "Simulated vs measured speed");
  const metrics = h("div", { "data-testid": "validation-metrics" });
  const runPick = select([["", "choose a run"], ...runs.map((r) => [r.id, `Run ${r.id}: ${r.profile} on ${r.cycle}${r.group ? ` (${r.group})` : ""}`])], params().get("run") || "", { id: "validation-run" });
  const recPick = select([["", "choose a recording"], ...recordings.map((r) => [r.id, `Recording ${r.id}: ${r.name} (${r.profile || "?"})`])], params().get("recording") || "", { id: "validation-recording" });
  const status = h("p", { class: "muted", role: "status" });
  const plotsEl = h("div", { class: "plots", hidden: true }, h("figure", {}, left), h("figure", {}, right));
  const radiusOf = (name) => profiles.find((p) => p.name === name)?.data?.drive_wheel_radius_m;

  const showCurves = async (doc, radiusM, label) => {
    const k = radiusM ? radiusM * 3.6 : 1;
    const unit = radiusM ? "km/h" : "rad/s";
    const sc = (a) => a.map((v) => (v === null ? null : v * k));
    const fig = (side, sim, meas, letter) => ({
      data: [line("experiment (measured)", doc.t_s, sc(meas), COLORS.reference), line("simulation model", doc.t_s, sc(sim), side === "left" ? COLORS.left : COLORS.right, { line: { width: 1.6, dash: "dash", color: side === "left" ? COLORS.left : COLORS.right } })],
      layout: layout(`(${letter}) ${side === "left" ? "Left" : "Right"} side actual speed`, `v (${unit})`),
    });
    const a = fig("left", doc.simulated_l_rad_s, doc.measured_l_rad_s, "a");
    const b = fig("right", doc.simulated_r_rad_s, doc.measured_r_rad_s, "b");
    mount(title, `Simulated vs measured speed: ${label}`);
    plotsEl.hidden = false;
    await Promise.all([plot(left, a.data, a.layout), plot(right, b.data, b.layout)]);
    const v = doc.validation || doc;
    mount(
      metrics,
      h(
        "table",
        { class: "data" },
        h("thead", {}, h("tr", {}, ["Side", "RMSE", "max |error|", "NRMSE"].map((c) => h("th", { scope: "col" }, c)))),
        h("tbody", {}, ["left", "right"].map((s) => h("tr", {}, h("th", { scope: "row" }, s), h("td", {}, `${num(v[s]?.rmse_kmh, 3)} km/h (${num(v[s]?.rmse_rad_s, 4)} rad/s)`), h("td", {}, `${num(v[s]?.max_abs_kmh, 3)} km/h`), h("td", {}, share(v[s]?.nrmse, 2))))),
      ),
      h("p", { class: "muted" }, `Status: ${v.status || "—"}`),
    );
  };

  const showRun = async () => {
    if (!runPick.value) return;
    setParams({ run: runPick.value, recording: null });
    recPick.value = "";
    status.textContent = "Replaying the run's drive torques through the bench model…";
    try {
      const run = runs.find((r) => String(r.id) === runPick.value);
      const doc = await get(`/api/runs/${runPick.value}/validation?points=2000`);
      await showCurves(doc, radiusOf(run?.profile), `run ${runPick.value}`);
      status.textContent = "";
    } catch (err) {
      status.textContent = `Could not validate: ${err.message}`;
    }
  };
  const showRecording = async (id = recPick.value) => {
    if (!id) return;
    setParams({ recording: id, run: null });
    runPick.value = "";
    status.textContent = "Loading the recording…";
    try {
      const doc = await get(`/api/recordings/${id}?points=2000`);
      await showCurves(doc, radiusOf(doc.profile), `recording ${id} (${doc.name}), uploaded ${when(doc.created_at)}`);
      status.textContent = "";
    } catch (err) {
      status.textContent = `Could not load: ${err.message}`;
    }
  };
  runPick.addEventListener("change", showRun);
  recPick.addEventListener("change", () => showRecording());

  main.append(
    h("h1", {}, "Model validation"),
    h("p", { class: "muted" }, "Section 6.2: the measured drive torques are the input of the bench simulation model; the simulated and measured speeds of each side are compared (Figs. 14–15)."),
    h("section", { class: "card" }, h("div", { class: "fields wide" }, field("Run", runPick), field("Recorded data", recPick)), status),
    h("section", { class: "card" }, title, metrics),
    plotsEl,
    ...(can("operator") ? [uploadForm(profiles, (created) => showRecording(String(created.id)))] : []),
  );
  if (runPick.value) await showRun();
  else if (recPick.value) await showRecording();
  else status.textContent = "Choose a run or a recording.";
  return () => [left, right].forEach(purge);
}

function uploadForm(profiles, onDone) {
  const file = h("input", { type: "file", accept: ".csv,.mf4,.mdf", required: true });
  const profile = select(nameOptions(profiles), profiles[0]?.name, {});
  const bench = benchParameters("combined");
  const name = h("input", { maxlength: 128 });
  const submit = h("button", { type: "submit" }, "Upload and validate");
  const form = h(
    "form",
    { class: "card", novalidate: true, "aria-labelledby": "rec-title" },
    h("h2", { id: "rec-title" }, "Upload recorded data"),
    h("p", { class: "hint" }, "CSV with t_s, slope_deg, T_d_l_Nm, T_d_r_Nm, omega_act_l_rad_s, omega_act_r_rad_s (or an MDF4 file with those channels), recorded on a bench or a vehicle."),
    h("div", { class: "fields" }, field("File", file, { path: "file" }), field("Profile", profile, { path: "profile" }), field("Bench parameters", bench, { path: "bench_parameters" }), field("Name", name, { path: "name" })),
    h("p", { class: "form-error", hidden: true }),
    h("div", { class: "actions" }, submit),
  );
  onSubmit(form, submit, async () => {
    const body = new FormData();
    if (file.files[0]) body.set("file", file.files[0]);
    body.set("profile", profile.value);
    const bp = bench.value();
    body.set("bench_parameters", typeof bp === "string" ? bp : JSON.stringify(bp));
    if (name.value) body.set("name", name.value);
    const created = await api("POST", "/api/recordings", body);
    await onDone(created);
  });
  return form;
}
