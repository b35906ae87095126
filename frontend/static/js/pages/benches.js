// Benches: each controller worker's state, capabilities, heartbeat and loop statistics;
// admins register a bench (its token is shown once). A bench's own page (/benches/NAME):
// its verifications (the last one check by check, the history, when the daily check and
// the full verification are due, a certificate per verification), its last identification
// (the identified values and the measured against fitted speed per experiment); operators
// start a daily check, a full verification or an identification and watch it run.

import { ApiError, get, post } from "../api.js";
import { ago, field, h, mount, num, table, toast, verdictBadge, when } from "../dom.js";
import { BUILTIN_BENCHES, CONTROLLERS, nameOptions, select } from "../controls.js";
import { clearErrors, onSubmit, showErrors } from "../errors.js";
import { COLORS, layout, line, plot, purge } from "../plots.js";
import { can, meta, refreshBenches, store, subscribe } from "../store.js";

const JOB_POLL_MS = 1000;
const ENDED = new Set(["completed", "failed"]);

export async function render(main, [ref] = []) {
  if (ref) return benchPage(main, decodeURIComponent(ref));
  const listEl = h("div", { class: "grid2" });
  const draw = () => {
    if (!store.benches.length) {
      mount(listEl, h("p", { class: "muted" }, "No bench registered yet."));
      return;
    }
    mount(listEl, store.benches.map(benchCard));
  };
  main.append(h("h1", {}, "Benches"), listEl, ...(can("admin") ? [registerForm()] : []));
  await refreshBenches();
  draw();
  return subscribe(draw);
}

function benchCard(b) {
  const ls = b.loop_stats || {};
  const caps = b.capabilities || {};
  return h(
    "section",
    { class: "card bench-card", "data-bench": b.name },
    h("h2", {}, b.name, " ", h("span", { class: `badge state-${b.state}` }, b.state), " ", b.connected ? h("span", { class: "badge level-ok" }, "connected") : h("span", { class: "badge state-offline" }, "not connected")),
    b.description ? h("p", { class: "muted" }, b.description) : null,
    h("p", {}, h("a", { class: "button secondary small", href: `/benches/${encodeURIComponent(b.name)}` }, "Verification and identification")),
    h(
      "dl",
      { class: "kv" },
      h("dt", {}, "Current run"),
      h("dd", {}, b.current_run ? h("a", { href: `/runs/${b.current_run}` }, `Run ${b.current_run}`) : "none"),
      h("dt", {}, "Queued runs"),
      h("dd", {}, b.queued_runs.length ? b.queued_runs.join(", ") : "none"),
      h("dt", {}, "Last heartbeat"),
      h("dd", {}, ago(b.last_heartbeat_at)),
      h("dt", {}, "Software"),
      h("dd", {}, b.software_version || "—"),
      h("dt", {}, "Backend"),
      h("dd", {}, caps.backend ? `${caps.backend}${caps.simulated ? " (simulated)" : ""}, ${caps.interface || ""} ${caps.bitrate_bps ? `${num(caps.bitrate_bps / 1000, 0)} kbit/s` : ""}` : "—"),
      h("dt", {}, "Paces"),
      h("dd", {}, (caps.paces || []).join(", ") || "—"),
      h("dt", {}, "CAN bus load"),
      h("dd", {}, caps.bus_load != null ? `${num(caps.bus_load * 100, 1)} %${caps.bus_load_warning ? " (high)" : ""}` : "—"),
      h("dt", {}, "Loop (last run)"),
      h("dd", {}, ls.ticks ? `${num(ls.ticks, 0)} ticks, ${ls.overruns} overruns, period error p99 ${num(ls.period_error_p99_us, 0)} µs, CAN RTT p99 ${num(ls.can_rtt_p99_us, 0)} µs` : "—"),
    ),
  );
}

function registerForm() {
  const name = h("input", { name: "name", required: true });
  const description = h("input", { name: "description" });
  const result = h("div", { role: "status" });
  const form = h(
    "form",
    { class: "card", "aria-labelledby": "register-title" },
    h("h2", { id: "register-title" }, "Register a bench"),
    h("div", { class: "fields" }, field("Name", name, { path: "name" }), field("Description", description, { path: "description" })),
    h("p", { class: "form-error", hidden: true }),
    h("div", { class: "actions" }, h("button", { type: "submit" }, "Register")),
    result,
  );
  onSubmit(form, null, async () => {
    const b = await post("/api/benches", { name: name.value, description: description.value });
    mount(
      result,
      h("p", {}, `Bench ${b.name} registered. Its token (shown once — copy it now):`),
      h("pre", {}, b.token),
      h("p", { class: "hint" }, `Start its worker with: ddtv controller --server ws://${location.host}/ws/bench --token <token>`),
    );
    refreshBenches();
  });
  return form;
}

// --- one bench: verification and identification ------------------------------------------

async function benchPage(main, name) {
  const base = `/api/benches/${encodeURIComponent(name)}`;
  const [profiles, stored, info] = await Promise.all([get("/api/profiles"), get("/api/bench-parameters"), meta()]);
  const dueEl = h("dl", { class: "kv", "data-testid": "bench-due" });
  const jobEl = h("div", { role: "status", "data-testid": "job-status" });
  const lastEl = h("div", { "data-testid": "last-verification" });
  const historyEl = h("div", { class: "table-wrap", "data-testid": "verification-history" });
  const identEl = h("div", { "data-testid": "last-identification" });
  const plots = [];
  let timer = null;
  let gone = false;
  let watching = null;

  const paramNames = () => [...new Set([...BUILTIN_BENCHES, ...stored.map((s) => s.name)])].sort();
  // the bench's own identified model, once there is one: what its checks should run with
  const identified = `${name}-identified`;
  const defaultParameters = stored.some((s) => s.name === identified) ? identified : info.default_bench_parameters;
  const form = can("operator") ? jobForm(profiles, paramNames(), defaultParameters, start) : null;

  main.append(
    h("div", { class: "page-head" }, h("h1", {}, `Bench ${name}`), h("a", { class: "button secondary small", href: "/benches" }, "All benches")),
    h("div", { class: "grid2" }, h("section", { class: "card" }, h("h2", {}, "Verification due"), dueEl, jobEl), form ? form.el : null),
    h("section", { class: "card" }, h("h2", {}, "Last verification"), lastEl),
    h("section", { class: "card" }, h("h2", {}, "Verification history"), historyEl),
    h("section", { class: "card" }, h("h2", {}, "Last identification"), identEl),
  );

  async function start(kind, body) {
    const url = kind === "identify" ? `${base}/identify` : `${base}/verify`;
    const answer = await post(url, body);
    watch({ id: answer.job_id, kind, state: answer.state, request: body });
  }

  function watch(job) {
    watching = job.id;
    showJob(job);
    clearTimeout(timer);
    const poll = async () => {
      if (gone || watching !== job.id) return;
      let now;
      try {
        now = await get(`/api/jobs/${job.id}`);
      } catch {
        timer = setTimeout(poll, JOB_POLL_MS); // the top bar shows the connection
        return;
      }
      if (gone || watching !== job.id) return;
      showJob(now);
      if (ENDED.has(now.state)) {
        watching = null;
        if (form) form.busy(false);
        if (now.state === "failed") toast(`Job ${now.id} failed: ${now.detail}`, "error");
        await load().catch(() => {}); // keep the last view; the top bar shows the connection
        if (now.kind === "identify" && now.result?.saved_as && form) {
          form.addParameterSet(now.result.saved_as.name);
        }
        return;
      }
      timer = setTimeout(poll, JOB_POLL_MS);
    };
    if (form) form.busy(true);
    timer = setTimeout(poll, ENDED.has(job.state) ? 0 : JOB_POLL_MS);
  }

  function showJob(job) {
    const what = jobTitle(job);
    mount(
      jobEl,
      h(
        "p",
        { "data-job": job.id, "data-state": job.state },
        `${what} (job ${job.id}): `,
        h("span", { class: `badge state-${job.state}` }, job.state),
        job.state === "running" && job.started_at ? ` since ${ago(job.started_at)}` : null,
        // on a bench on CAN: which experiment runs, as a run of its own (its live page)
        job.state === "running" && job.detail ? h("span", { class: "muted", "data-testid": "job-progress" }, ` · ${job.detail}`) : null,
        job.state === "completed" && job.kind === "verify" ? [" ", verdictBadge(job.passed)] : null,
        job.state === "failed" ? h("span", { class: "form-error" }, ` ${job.detail}`) : null,
      ),
    );
  }

  async function load() {
    let doc;
    try {
      doc = await get(`${base}/verifications`);
    } catch (err) {
      if (err instanceof ApiError && err.status === 404) {
        mount(lastEl, h("p", { class: "form-error" }, `No bench ${name}.`));
        return;
      }
      throw err;
    }
    if (gone) return;
    mount(dueEl, dueRow("Daily check", doc.daily_due_at), dueRow("Full verification", doc.full_due_at));
    const done = doc.verifications.filter((j) => j.state === "completed");
    mount(lastEl, done.length ? verificationView(done[0]) : h("p", { class: "muted" }, "Not verified yet."));
    mount(historyEl, historyTable(doc.verifications));
    for (const el of plots.splice(0)) purge(el);
    const ident = doc.identifications.find((j) => j.state === "completed");
    mount(identEl, ident ? identificationView(ident, plots) : h("p", { class: "muted" }, "Not identified yet."));
    for (const el of plots) plot(el, el.figure.data, el.figure.layout);
    // a job queued or running when the page opened (from another console, too)
    const active = [...doc.verifications, ...doc.identifications].filter((j) => !ENDED.has(j.state)).sort((a, b) => a.id - b.id)[0];
    if (active && watching === null) watch(active);
  }

  await load();
  return () => {
    gone = true;
    clearTimeout(timer);
    for (const el of plots) purge(el);
  };
}

function jobTitle(job) {
  if (job.kind === "identify") return "Identification";
  return job.request?.daily ? "Daily check" : "Full verification";
}

function dueRow(label, at) {
  let text;
  if (!at) text = h("span", { class: "badge level-warn", "data-due": "never" }, "due now (never passed)");
  else if (new Date(at).getTime() < Date.now()) text = [h("span", { class: "badge fail", "data-due": "overdue" }, "overdue"), ` since ${when(at)}`];
  else text = h("span", { "data-due": "due" }, `due ${when(at)}`);
  return [h("dt", {}, label), h("dd", {}, text)];
}

function jobForm(profiles, parameterSets, defaultParameters, start) {
  const profile = select(nameOptions(profiles), profiles.find((p) => p.name === "30t")?.name || profiles[0]?.name, { name: "profile" });
  const params = select(parameterSets, defaultParameters, { name: "bench_parameters" });
  const controller = select(CONTROLLERS, CONTROLLERS[0], { name: "controller" });
  const button = (label, testid, action) => h("button", { type: "button", "data-testid": testid, onclick: () => run(action) }, label);
  const buttons = [
    button("Daily check", "start-daily", () => start("verify", verifyBody(true))),
    button("Full verification", "start-full", () => start("verify", verifyBody(false))),
    button("Identify", "start-identify", () => start("identify", { bench_parameters: params.value })),
  ];
  const form = h(
    "form",
    { class: "card", "aria-labelledby": "bench-job-title", onsubmit: (e) => e.preventDefault() },
    h("h2", { id: "bench-job-title" }, "Verify or identify"),
    h(
      "div",
      { class: "fields" },
      field("Profile", profile, { path: "profile", hint: "the vehicle a verification emulates" }),
      field("Bench parameters", params, { path: "bench_parameters", hint: "plant and controller model (an identified set by name)" }),
      field("Controller", controller, { path: "controller" }),
    ),
    h("p", { class: "form-error", hidden: true }),
    h("div", { class: "actions" }, buttons),
  );
  function verifyBody(daily) {
    return { profile: profile.value, bench_parameters: params.value, controller: controller.value, daily };
  }
  async function run(action) {
    clearErrors(form);
    busy(true);
    try {
      await action();
    } catch (err) {
      showErrors(form, err);
      busy(false);
    }
  }
  function busy(on) {
    for (const b of buttons) b.disabled = on;
  }
  return {
    el: form,
    busy,
    /** A set an identification just saved: offered, and chosen for the next job. */
    addParameterSet(name) {
      if (![...params.options].some((o) => o.value === name)) params.append(h("option", { value: name }, name));
      params.value = name;
    },
  };
}

function fmt(value, unit) {
  if (value === null || value === undefined || (typeof value === "number" && !Number.isFinite(value))) return "not measured";
  const text = Math.abs(value) >= 1000 || value === 0 ? num(value, value === 0 ? 0 : 1) : Number(value).toPrecision(4);
  return unit ? `${text} ${unit}` : text;
}

function certificateLink(job) {
  return h("a", { class: "button secondary small", href: `/api/jobs/${job.id}/certificate.pdf`, download: `verification-${job.id}.pdf`, "data-testid": "certificate" }, "Certificate (PDF)");
}

function verificationView(job) {
  const r = job.result || {};
  const checks = r.checks || [];
  return h(
    "div",
    {},
    h(
      "p",
      { class: "actions" },
      verdictBadge(job.passed),
      `${jobTitle(job)} (job ${job.id}), ended ${when(job.ended_at)}; profile ${job.request?.profile}, bench parameters ${r.bench_parameters}, controller ${job.request?.controller}`,
      certificateLink(job),
    ),
    r.model_source ? h("p", { class: "hint" }, `Controller model: ${r.model_source}`) : null,
    h(
      "div",
      { class: "table-wrap" },
      table(
        ["Check", "Result", "Measured", "Expected", "Tolerance", "Detail"],
        checks.map((c) => [c.name, verdictBadge(c.passed), fmt(c.measured, c.unit), fmt(c.expected, c.unit), `± ${fmt(c.tolerance, c.unit)}`, c.detail]),
        { "data-testid": "checks" },
      ),
    ),
  );
}

function historyTable(jobs) {
  return table(
    ["Job", "Kind", "Profile", "Bench parameters", "State", "Verdict", "Ended", ""],
    jobs.map((j) => [
      String(j.id),
      jobTitle(j),
      j.request?.profile || "—",
      j.result?.bench_parameters || (typeof j.request?.bench_parameters === "string" ? j.request.bench_parameters : "default"),
      h("span", { class: `badge state-${j.state}` }, j.state),
      j.state === "completed" ? verdictBadge(j.passed) : j.state === "failed" ? j.detail : "—",
      when(j.ended_at),
      j.state === "completed" ? certificateLink(j) : "",
    ]),
    { class: "data compact" },
  );
}

/** "inertia_kg_m2" -> ["inertia", "kg·m²"]: the unit is the key's suffix. */
const UNITS = [
  ["_kg_m2", "kg·m²"],
  ["_nm_s_rad", "N·m·s/rad"],
  ["_nm", "N·m"],
  ["_samples", "samples"],
  ["_s", "s"],
];
function quantity(key) {
  for (const [suffix, unit] of UNITS) {
    if (key.endsWith(suffix)) return [key.slice(0, -suffix.length).replaceAll("_", " "), unit];
  }
  return [key.replaceAll("_", " "), ""];
}

function plusMinus(entry) {
  if (!entry || typeof entry !== "object") return fmt(entry);
  const v = fmt(entry.value);
  return entry.standard_error === null || entry.standard_error === undefined ? v : `${v} ± ${Number(entry.standard_error).toPrecision(2)}`;
}

function identificationView(job, plots) {
  const r = job.result || {};
  const ident = r.identified || {};
  const keys = Object.keys(ident.left || {});
  const rows = keys.map((key) => {
    const [label, unit] = quantity(key);
    return [label, plusMinus(ident.left[key]), plusMinus(ident.right?.[key]), unit];
  });
  const figures = (r.plots || []).map((p, i) => {
    const el = h("div", { class: "plot", id: `ident-plot-${i}`, "data-experiment": p.name });
    el.figure = experimentFigure(p);
    plots.push(el);
    return h("figure", {}, el);
  });
  return h(
    "div",
    {},
    h(
      "p",
      {},
      `Identification (job ${job.id}), ended ${when(job.ended_at)}`,
      r.saved_as ? `; saved as bench parameter set ${r.saved_as.name}, version ${r.saved_as.version}` : "",
    ),
    h("div", { class: "table-wrap" }, table(["Parameter", "Left", "Right", "Unit"], rows, { "data-testid": "identified" })),
    h("div", { class: "plots" }, figures),
  );
}

function experimentFigure(p) {
  const dashed = (color) => ({ line: { color, width: 1.6, dash: "dash" } });
  const data = [
    line("measured left", p.t_s, p.left.measured_rad_s, COLORS.left),
    line("fitted left", p.t_s, p.left.fitted_rad_s, COLORS.reference, dashed(COLORS.left)),
    line("measured right", p.t_s, p.right.measured_rad_s, COLORS.right),
    line("fitted right", p.t_s, p.right.fitted_rad_s, COLORS.reference, dashed(COLORS.right)),
  ];
  return { data, layout: layout(`${p.name}: measured and fitted speed`, "ω (rad/s)") };
}
