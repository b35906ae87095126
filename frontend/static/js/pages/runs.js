// Run history with filters (profile, schedule, state, dates), selection for comparing, and
// the form that starts a single run.

import { get, post, query } from "../api.js";
import { field, h, mount, stateBadge, verdictBadge, when } from "../dom.js";
import { benchParameters, CONTROLLERS, nameOptions, select, terrainSelect } from "../controls.js";
import { clearErrors, onSubmit, showErrors } from "../errors.js";
import { navigate, params, setParams } from "../router.js";
import { can, meta } from "../store.js";

const PACE_NOTES = {
  realtime: "500 Hz on the bench clock",
  lockstep: "the 500 Hz loop over the bus, frame for frame, as fast as it goes",
  fast: "the batch simulator, about 100 × real time",
};

export async function render(main) {
  const [profiles, schedules, cycles, benches, { paces, run_states: runStates }, terrains] = await Promise.all([
    get("/api/profiles"),
    get("/api/schedules"),
    get("/api/cycles"),
    get("/api/benches"),
    meta(),
    get("/api/terrains"),
  ]);
  const p = params();
  const filters = {
    profile: select([["", "any profile"], ...nameOptions(profiles)], p.get("profile") || "", { name: "profile" }),
    schedule: select([["", "any schedule"], ...schedules.map((s) => [s.id, s.name])], p.get("schedule") || "", { name: "schedule" }),
    state: select([["", "any state"], ...runStates.map((s) => [s, s])], p.get("state") || "", { name: "state" }),
    since: h("input", { type: "date", name: "since", value: p.get("since") || "" }),
    until: h("input", { type: "date", name: "until", value: p.get("until") || "" }),
  };
  const filterForm = h(
    "form",
    { class: "card", "aria-label": "Filters" },
    h("h2", {}, "Filters"),
    h(
      "div",
      { class: "fields" },
      field("Profile", filters.profile, { path: "profile" }),
      field("Schedule", filters.schedule, { path: "schedule" }),
      field("State", filters.state, { path: "state" }),
      field("From (date)", filters.since, { path: "since" }),
      field("To (date)", filters.until, { path: "until" }),
    ),
    h("p", { class: "form-error", hidden: true }),
    h("div", { class: "actions" }, h("button", { type: "submit" }, "Apply filters"), h("button", { type: "reset", class: "secondary" }, "Clear")),
  );
  const selected = new Set();
  const compareButton = h("button", { type: "button", class: "secondary", disabled: true }, "Compare selected");
  compareButton.addEventListener("click", () => navigate(`/compare?runs=${[...selected].join(",")}`));
  const listEl = h("div", { class: "table-wrap", "data-testid": "run-history", "aria-busy": "true" });
  // Each load supersedes the ones before it: a slow answer to an earlier filter must not
  // replace the list of a later one (nor drop what was ticked on it).
  let loads = 0;

  const load = async () => {
    const seq = ++loads;
    listEl.setAttribute("aria-busy", "true");
    const q = {
      profile: filters.profile.value,
      schedule: filters.schedule.value,
      state: filters.state.value,
      since: filters.since.value ? new Date(`${filters.since.value}T00:00:00`).toISOString() : "",
      until: filters.until.value ? new Date(`${filters.until.value}T23:59:59.999`).toISOString() : "",
      limit: 200,
    };
    setParams({
      profile: q.profile,
      schedule: q.schedule,
      state: q.state,
      since: filters.since.value,
      until: filters.until.value,
    });
    clearErrors(filterForm);
    try {
      const runs = await get(`/api/runs${query(q)}`);
      if (seq !== loads) return;
      renderList(listEl, runs, selected, compareButton);
    } catch (err) {
      if (seq !== loads) return;
      showErrors(filterForm, err);
    }
    listEl.setAttribute("aria-busy", "false");
  };
  filterForm.addEventListener("submit", (e) => {
    e.preventDefault();
    load();
  });
  filterForm.addEventListener("reset", () => setTimeout(load, 0));

  main.append(
    h("div", { class: "page-head" }, h("h1", {}, "Runs"), h("div", { class: "actions" }, compareButton)),
    filterForm,
    h("section", { class: "card" }, h("h2", {}, "History"), listEl),
    ...(can("operator") ? [newRunForm(profiles, cycles, benches, paces, terrains)] : []),
  );
  await load();
  if (location.hash === "#new-run") document.getElementById("new-run")?.scrollIntoView();
}

function renderList(el, runs, selected, compareButton) {
  const update = () => {
    compareButton.disabled = selected.size < 2;
    compareButton.textContent = `Compare selected (${selected.size})`;
  };
  // a run stays selected while the filters still list it
  const listed = new Set(runs.map((r) => r.id));
  for (const id of [...selected]) if (!listed.has(id)) selected.delete(id);
  update();
  mount(
    el,
    h(
      "table",
      { class: "data", "data-testid": "run-table" },
      h("thead", {}, h("tr", {}, ["", "Run", "Created", "Profile", "Cycle", "Schedule · group", "Bench", "Pace", "State", "Verdict"].map((c) => h("th", { scope: "col" }, c)))),
      h(
        "tbody",
        {},
        runs.length
          ? runs.map((r) => {
              // an open-loop experiment emulates no load: nothing of it compares with a run's
              const box = r.open_loop
                ? h("input", { type: "checkbox", disabled: true, title: "An open-loop experiment (no load emulated): not compared", "aria-label": `Run ${r.id} is an open-loop experiment: not compared` })
                : h("input", { type: "checkbox", "aria-label": `Select run ${r.id} to compare` });
              box.checked = selected.has(r.id);
              const tr = h(
                "tr",
                { "data-run": r.id, class: box.checked ? "selected" : null },
                h("td", {}, box),
                h("td", {}, h("a", { href: `/runs/${r.id}` }, `Run ${r.id}`)),
                h("td", {}, when(r.created_at)),
                h("td", {}, `${r.profile} v${r.profile_version}`),
                h("td", {}, r.cycle),
                h("td", {}, r.schedule ? `${r.schedule} · ${r.group}` : "—"),
                h("td", {}, r.bench || "—"),
                h("td", {}, r.pace),
                h("td", {}, stateBadge(r)),
                h("td", {}, r.criteria?.length ? verdictBadge(r.passed) : "—"),
              );
              box.addEventListener("change", () => {
                if (box.checked) selected.add(r.id);
                else selected.delete(r.id);
                tr.classList.toggle("selected", box.checked);
                update();
              });
              return tr;
            })
          : h("tr", {}, h("td", { colspan: 10, class: "muted" }, "No run matches.")),
      ),
    ),
  );
}

function newRunForm(profiles, cycles, benches, paces, terrains) {
  const profile = select(nameOptions(profiles), "20t", { name: "profile", id: "run-profile" });
  const cycle = select(cycles.map((c) => [c.name, `${c.name} (${c.duration_s} s)`]), "straight", { name: "cycle", id: "run-cycle" });
  const bench = select([["", "any free bench"], ...benches.map((b) => [b.name, `${b.name} (${b.state})`])], "", { name: "bench", id: "run-bench" });
  const params_ = benchParameters("combined");
  params_.control.id = "run-bench-parameters";
  const controller = select(CONTROLLERS, "speed-tracking", { name: "controller", id: "run-controller" });
  const terrain = terrainSelect(terrains, "hard", { id: "run-terrain" });
  // the first pace, realtime, is the server's default
  const paceRadios = paces.map((pace, i) => h("input", { type: "radio", name: "pace", value: pace, id: `pace-${pace}`, checked: i === 0 }));
  const submit = h("button", { type: "submit" }, "Start run");
  const form = h(
    "form",
    { class: "card", id: "new-run", "aria-labelledby": "new-run-title" },
    h("h2", { id: "new-run-title" }, "Start a single run"),
    h(
      "div",
      { class: "fields" },
      field("Profile", profile, { path: "profile" }),
      field("Cycle", cycle, { path: "cycle" }),
      field("Bench", bench, { path: "bench" }),
      field("Bench parameters", params_, { path: "bench_parameters" }),
      field("Controller", controller, { path: "controller" }),
      field("Terrain", terrain, { path: "terrain", hint: "hard for a course: it names its terrains row by row" }),
    ),
    h(
      "fieldset",
      { "data-path": "pace" },
      h("legend", {}, "Pace"),
      h(
        "div",
        { class: "radio-row" },
        paceRadios.map((radio) => h("label", { for: radio.id }, radio, PACE_NOTES[radio.value] ? `${radio.value} (${PACE_NOTES[radio.value]})` : radio.value)),
      ),
    ),
    h("p", { class: "form-error", hidden: true }),
    h("div", { class: "actions" }, submit),
  );
  onSubmit(form, submit, async () => {
    const body = {
      profile: profile.value,
      cycle: cycle.value,
      pace: paceRadios.find((radio) => radio.checked).value,
      bench_parameters: params_.value(),
      controller: controller.value,
      terrain: terrain.value,
    };
    if (bench.value) body.bench = bench.value;
    const run = await post("/api/runs", body);
    navigate(`/runs/${run.id}`);
  });
  return form;
}
