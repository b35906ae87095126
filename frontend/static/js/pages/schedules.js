// Schedules: test groups (profile × cycle × bench parameters × controller × repetitions)
// with acceptance criteria; create, edit, and start on a bench, realtime or fast.

import { del, get, post, put } from "../api.js";
import { duration, field, h, mount, toast } from "../dom.js";
import { benchParameters, CONTROLLERS, METRICS, nameOptions, OPS, select, terrainSelect } from "../controls.js";
import { onSubmit, showErrors } from "../errors.js";
import { params, setParams } from "../router.js";
import { can, meta } from "../store.js";
import { campaignCard } from "./dashboard.js";

const POLL_MS = 2000;

export async function render(main) {
  const [profiles, cycles, benches, { paces }, terrains] = await Promise.all([
    get("/api/profiles"),
    get("/api/cycles"),
    get("/api/benches"),
    meta(),
    get("/api/terrains"),
  ]);
  let schedules = await get("/api/schedules");
  const listEl = h("div", { class: "table-wrap" });
  const editorEl = h("div", {});
  const ctx = { profiles, cycles, benches, paces, terrains };
  let current = null;

  const open = (schedule) => {
    if (current) current.destroy();
    current = scheduleView(schedule, ctx, async (saved) => {
      schedules = await get("/api/schedules");
      drawList();
      open(schedules.find((s) => s.id === saved.id) || null);
    });
    mount(editorEl, current.el);
    setParams({ id: schedule ? schedule.id : "new" });
  };
  const drawList = () =>
    mount(
      listEl,
      h(
        "table",
        { class: "data", "data-testid": "schedule-list" },
        h("thead", {}, h("tr", {}, ["Schedule", "Groups", "Cycle time", ""].map((c) => h("th", { scope: "col" }, c)))),
        h(
          "tbody",
          {},
          schedules.map((s) =>
            h(
              "tr",
              { "data-schedule": s.name },
              h("td", {}, s.name),
              h("td", {}, String(s.groups.length)),
              h("td", {}, duration(s.groups.reduce((t, g) => t + g.duration_s * g.repetitions, 0))),
              h("td", {}, h("button", { type: "button", class: "secondary small", onclick: () => open(s) }, "Open")),
            ),
          ),
        ),
      ),
    );
  const newButton = h("button", { type: "button", onclick: () => open(null) }, "New schedule");
  main.append(
    h("div", { class: "page-head" }, h("h1", {}, "Schedules"), can("operator") ? h("div", { class: "actions" }, newButton) : null),
    h("div", { class: "split" }, h("section", { class: "card" }, h("h2", {}, "Schedules"), listEl), editorEl),
  );
  drawList();
  const want = params().get("id");
  if (want === "new" && can("operator")) open(null);
  else open(schedules.find((s) => String(s.id) === want) || schedules[0] || null);
  return () => current && current.destroy();
}

function scheduleView(schedule, ctx, onSaved) {
  const editable = can("operator");
  const campaignsEl = h("div", { "data-testid": "schedule-campaigns" });
  const form = scheduleForm(schedule, ctx, editable, onSaved);
  const parts = [];
  let timer = null;
  if (schedule) {
    if (editable) parts.push(startPanel(schedule, ctx, () => loadCampaigns()));
    parts.push(h("section", { class: "card" }, h("h2", {}, "Campaigns of this schedule"), campaignsEl));
  }
  parts.push(form);
  const loadCampaigns = async () => {
    if (!schedule) return;
    try {
      const all = await get("/api/campaigns?limit=50");
      const mine = all.filter((c) => c.schedule_id === schedule.id).slice(0, 5);
      mount(
        campaignsEl,
        mine.length
          ? mine.map((c) =>
              h(
                "div",
                { class: "group-card" },
                campaignCard(c, c.state !== "running"),
                h(
                  "p",
                  { class: "actions" },
                  h("a", { class: "button secondary small", href: `/api/schedules/${schedule.id}/report.pdf?campaign=${c.id}`, download: `campaign-${c.id}.pdf` }, "Campaign report (PDF)"),
                  h("a", { class: "button secondary small", href: `/api/schedules/${schedule.id}/report.csv?campaign=${c.id}`, download: `campaign-${c.id}.csv` }, "Campaign table (CSV)"),
                  h("a", { class: "button secondary small", href: `/runs?schedule=${schedule.id}` }, "Runs"),
                ),
              ),
            )
          : h("p", { class: "muted" }, "Not started yet."),
      );
    } catch {
      // keep the last view; the top bar shows the connection
    }
  };
  loadCampaigns();
  timer = setInterval(loadCampaigns, POLL_MS);
  return {
    el: h("div", {}, parts),
    destroy() {
      clearInterval(timer);
    },
  };
}

function startPanel(schedule, ctx, onStarted) {
  const bench = select([["", "any free bench"], ...ctx.benches.map((b) => [b.name, `${b.name} (${b.state}${b.connected ? "" : ", not connected"})`])], "", { name: "bench" });
  // the first pace, realtime, is the server's default
  const paceRadios = ctx.paces.map((pace, i) => h("input", { type: "radio", name: "start-pace", value: pace, id: `start-${pace}`, checked: i === 0 }));
  const submit = h("button", { type: "submit", "data-testid": "start-schedule" }, "Start schedule");
  const result = h("p", { role: "status" });
  const picks = schedule.groups.map((g, i) =>
    h("input", { type: "checkbox", id: `start-group-${i + 1}`, value: String(i + 1), checked: true }),
  );
  const summary = h("p", { class: "muted", "data-testid": "start-summary" });
  const chosen = () => schedule.groups.filter((_, i) => picks[i].checked);
  const describe = () => {
    const groups = chosen();
    const total = groups.reduce((t, g) => t + g.duration_s * g.repetitions, 0);
    summary.textContent = `${plural(groups.length, "group")}, ${plural(groups.reduce((n, g) => n + g.repetitions, 0), "run")}, ${duration(total)} of cycle time (realtime takes that long; lockstep goes as quick as the loop and the simulated bench; fast, the batch simulator, about 100 × real time).`;
  };
  for (const p of picks) p.addEventListener("change", describe);
  describe();
  const form = h(
    "form",
    { class: "card", "aria-labelledby": "start-title" },
    h("h2", { id: "start-title" }, `Start “${schedule.name}”`),
    h(
      "fieldset",
      { "data-path": "groups" },
      h("legend", {}, "Groups to run (in schedule order)"),
      h(
        "div",
        { class: "check-list" },
        schedule.groups.map((g, i) => h("label", { for: `start-group-${i + 1}` }, picks[i], `${i + 1}. ${g.name} (${g.repetitions} × ${duration(g.duration_s)})`)),
      ),
    ),
    summary,
    h("div", { class: "fields" }, field("Bench", bench, { path: "bench" })),
    h("fieldset", { "data-path": "pace" }, h("legend", {}, "Pace"), h("div", { class: "radio-row" }, paceRadios.map((radio) => h("label", { for: radio.id }, radio, radio.value)))),
    h("p", { class: "form-error", hidden: true }),
    h("div", { class: "actions" }, submit),
    result,
  );
  onSubmit(form, submit, async () => {
    const body = { pace: paceRadios.find((radio) => radio.checked).value };
    if (bench.value) body.bench = bench.value;
    if (chosen().length !== schedule.groups.length) body.groups = picks.filter((p) => p.checked).map((p) => Number(p.value));
    const started = await post(`/api/schedules/${schedule.id}/start`, body);
    mount(result, `Campaign ${started.campaign_id} queued: runs `, started.run_ids.map((id, i) => [i ? ", " : "", h("a", { href: `/runs/${id}` }, String(id))]), ".");
    onStarted(started);
  });
  return form;
}

function plural(n, word) {
  return `${n} ${word}${n === 1 ? "" : "s"}`;
}

function blankGroup(ctx) {
  return {
    name: "Group",
    profile: ctx.profiles[0]?.name,
    cycle: ctx.cycles[0]?.name,
    bench_parameters: "combined",
    controller: "speed-tracking",
    terrain: "hard",
    repetitions: 1,
    criteria: [{ metric: "mu.filtered.within_2pct", op: ">=", threshold: 0.99, label: "filtered mu within +-2 % for at least 99 % of samples" }],
  };
}

function scheduleForm(schedule, ctx, editable, onSaved) {
  const name = h("input", { name: "name", value: schedule ? schedule.name : "", required: true, readonly: !editable });
  const description = h("textarea", { name: "description", rows: 2, readonly: !editable, value: schedule ? schedule.description : "" });
  const groups = (schedule ? schedule.groups : [blankGroup(ctx)]).map((g) => ({
    ...g,
    criteria: (g.criteria || []).map((c) => ({ ...c })),
  }));
  const groupsEl = h("div", {});
  let editors = [];

  const drawGroups = () => {
    editors = groups.map((g, i) => groupEditor(g, i, groups.length, ctx, editable, (action) => {
      syncAll();
      if (action === "up" && i > 0) [groups[i - 1], groups[i]] = [groups[i], groups[i - 1]];
      if (action === "down" && i < groups.length - 1) [groups[i + 1], groups[i]] = [groups[i], groups[i + 1]];
      if (action === "remove") groups.splice(i, 1);
      drawGroups();
    }));
    mount(groupsEl, editors.map((e) => e.el));
  };
  const syncAll = () => editors.forEach((e, i) => Object.assign(groups[i], e.read()));
  const addGroup = h("button", { type: "button", class: "secondary", onclick: () => {
    syncAll();
    groups.push(blankGroup(ctx));
    drawGroups();
  } }, "Add group");
  const submit = h("button", { type: "submit" }, schedule ? "Save schedule" : "Create schedule");
  const remove = h("button", { type: "button", class: "danger" }, "Delete schedule");
  const form = h(
    "form",
    { class: "card", novalidate: true, "aria-labelledby": "schedule-title" },
    h("h2", { id: "schedule-title" }, schedule ? `Schedule: ${schedule.name}` : "New schedule"),
    h("div", { class: "fields" }, field("Name", name, { path: "name" })),
    field("Description", description, { path: "description" }),
    h("h3", {}, "Test groups (run in this order)"),
    groupsEl,
    h("p", { class: "form-error", hidden: true }),
    editable ? h("div", { class: "actions" }, addGroup, submit, schedule ? remove : null) : h("p", { class: "muted" }, "Viewers can look but not edit or start."),
  );
  drawGroups();
  onSubmit(form, submit, async () => {
    syncAll();
    const body = {
      name: name.value,
      description: description.value,
      groups: editors.map((ed) => ed.payload()),
    };
    const saved = schedule ? await put(`/api/schedules/${schedule.id}`, body) : await post("/api/schedules", body);
    toast(`Schedule ${saved.name} saved.`, "info");
    onSaved(saved);
  });
  remove.addEventListener("click", async () => {
    if (!confirm(`Delete schedule ${schedule.name}?`)) return;
    try {
      await del(`/api/schedules/${schedule.id}`);
      onSaved({ id: null });
    } catch (err) {
      showErrors(form, err);
    }
  });
  return form;
}

function groupEditor(g, i, count, ctx, editable, act) {
  const p = `groups.${i}`;
  const id = (k) => `g${i}-${k}`;
  const name = h("input", { id: id("name"), value: g.name, readonly: !editable });
  const profile = select(nameOptions(ctx.profiles), g.profile, { id: id("profile"), disabled: !editable });
  const cycle = select(ctx.cycles.map((c) => [c.name, `${c.name} (${duration(c.duration_s)})`]), g.cycle, { id: id("cycle"), disabled: !editable });
  const bench = benchParameters(g.bench_parameters, { disabled: !editable });
  bench.control.id = id("bench");
  const controller = select(CONTROLLERS, g.controller, { id: id("controller"), disabled: !editable });
  const terrain = terrainSelect(ctx.terrains, g.terrain, { id: id("terrain"), disabled: !editable });
  const reps = h("input", { id: id("reps"), type: "number", min: 1, max: 100, step: 1, value: g.repetitions, readonly: !editable });
  const criteria = g.criteria.map((c) => ({ ...c }));
  const critEl = h("div", {});
  let critRows = [];
  const drawCriteria = () => {
    critRows = criteria.map((c, j) => {
      const cp = `${p}.criteria.${j}`;
      const cid = (k) => `g${i}-c${j}-${k}`;
      const metric = select(METRICS, c.metric, { id: cid("metric"), disabled: !editable });
      const op = select(OPS, c.op, { id: cid("op"), disabled: !editable });
      const threshold = h("input", { id: cid("threshold"), type: "number", step: "any", value: c.threshold, readonly: !editable });
      const label = h("input", { id: cid("label"), value: c.label || "", readonly: !editable });
      const rm = editable ? h("button", { type: "button", class: "danger small", "aria-label": `Remove criterion ${j + 1}`, onclick: () => {
        readCriteria();
        criteria.splice(j, 1);
        drawCriteria();
      } }, "Remove") : null;
      const row = h(
        "div",
        { class: "criteria-row" },
        field("Metric", metric, { path: `${cp}.metric` }),
        field("Op", op, { path: `${cp}.op` }),
        field("Threshold", threshold, { path: `${cp}.threshold` }),
        field("Label", label, { path: `${cp}.label` }),
        h("div", { class: "field" }, rm),
      );
      return { row, read: () => ({ metric: metric.value, op: op.value, threshold: threshold.value === "" ? null : Number(threshold.value), label: label.value }) };
    });
    mount(
      critEl,
      critRows.length ? critRows.map((r) => r.row) : h("p", { class: "muted" }, "No acceptance criteria."),
      editable ? h("button", { type: "button", class: "secondary small", onclick: () => {
        readCriteria();
        criteria.push({ metric: "mu.filtered.within_5pct", op: ">=", threshold: 0.99, label: "" });
        drawCriteria();
      } }, "Add criterion") : null,
    );
  };
  const readCriteria = () => critRows.forEach((r, j) => Object.assign(criteria[j], r.read()));
  drawCriteria();
  const read = () => {
    readCriteria();
    let benchValue;
    try {
      benchValue = bench.value();
    } catch {
      benchValue = g.bench_parameters;
    }
    return {
      name: name.value,
      profile: profile.value,
      cycle: cycle.value,
      bench_parameters: benchValue,
      controller: controller.value,
      terrain: terrain.value,
      repetitions: reps.value === "" ? null : Number(reps.value),
      criteria: criteria.map((c) => ({ ...c })),
    };
  };
  const el = h(
    "div",
    { class: "group-card", "data-group": i },
    h(
      "h3",
      {},
      `Group ${i + 1}`,
      editable
        ? h(
            "span",
            { class: "actions" },
            h("button", { type: "button", class: "secondary small", disabled: i === 0, "aria-label": `Move group ${i + 1} up`, onclick: () => act("up") }, "↑"),
            h("button", { type: "button", class: "secondary small", disabled: i === count - 1, "aria-label": `Move group ${i + 1} down`, onclick: () => act("down") }, "↓"),
            h("button", { type: "button", class: "danger small", disabled: count === 1, onclick: () => act("remove") }, "Remove group"),
          )
        : null,
    ),
    h(
      "div",
      { class: "fields" },
      field("Group name", name, { path: `${p}.name` }),
      field("Profile", profile, { path: `${p}.profile` }),
      field("Cycle", cycle, { path: `${p}.cycle` }),
      field("Bench parameters", bench, { path: `${p}.bench_parameters` }),
      field("Controller", controller, { path: `${p}.controller` }),
      field("Terrain", terrain, { path: `${p}.terrain` }),
      field("Repetitions", reps, { path: `${p}.repetitions` }),
    ),
    h("h3", {}, "Acceptance criteria"),
    critEl,
  );
  return {
    el,
    read,
    payload() {
      const doc = read();
      doc.bench_parameters = bench.value(); // throws for bad JSON: shown on the form
      return doc;
    },
  };
}
