"""A realtime run watched live: the plots grow, the websocket comes back by itself and catches
up, and the E-STOP (button, or keyboard with the websockets down) ends the run."""

from __future__ import annotations

import io
import json
import re
from typing import Any

import pypdf
import pytest
from playwright.sync_api import Page, WebSocketRoute, expect
from sqlalchemy import select

from controller.data.builtin import load_cycle
from controller.procedures.experiments import EXPERIMENTS
from controller.vocabulary import Pace
from server.db.base import transaction
from server.db.models import Bench, Profile
from server.experiment_runs import experiment_cycle
from server.resolve import bench_config
from server.runs import new_run
from tests.e2e.conftest import FIG11, Console, shoot, trace_points, window_samples
from tests.server.conftest import wait_for

# The combined bench at its default safety settings. A late tick can still raise a
# tracking error warning, which the page shows.
COMBINED_BENCH = {"base": "combined"}
LIMIT_STATUS = re.compile(r"^(All limits OK|Limit warn raised)$")
SIDE_TRACES = (
    "load reference left",
    "actual load left",
    "load reference right",
    "actual load right",
)


def grows(page: Page, wait_ms: int = 1500) -> tuple[int, int]:
    """Samples in the live window now and ``wait_ms`` later, once the figure has drawn."""
    page.wait_for_function(
        """() => { const d = document.querySelector("#plot-run");
            return d && d.data && d.data.length && d.data[1].x.length > 0; }""",
        timeout=20_000,
    )
    before = window_samples(page)
    page.wait_for_timeout(wait_ms)
    return before, window_samples(page)


def start_campaign(console: Console, name: str, cycle: str) -> dict[str, Any]:
    """A one-group schedule of ``cycle`` started realtime; its run."""
    call = console.api()
    group = {
        "name": "realtime group",
        "profile": "20t",
        "cycle": cycle,
        "bench_parameters": COMBINED_BENCH,
        "criteria": [{"metric": "mu.filtered.within_5pct", "op": ">=", "threshold": 0.9}],
    }
    r = call("GET", f"/api/schedules/{name}")  # made by an earlier attempt (a rerun)
    if r.status_code != 200:
        r = call("POST", "/api/schedules", json={"name": name, "groups": [group]})
        assert r.status_code == 201, r.text
    r = call("POST", f"/api/schedules/{r.json()['id']}/start", json={"pace": "realtime"})
    assert r.status_code == 201, r.text
    doc: dict[str, Any] = call("GET", f"/api/runs/{r.json()['run_ids'][0]}").json()
    return doc


def check_slope_now(page: Page) -> None:
    """The strip's slope is the cycle's (``slopes``) at the strip's cycle time: both come from
    the newest sample, read together. The cycle moves on while the test runs (4 deg for its
    first 15 s, then steeper; a loaded machine gets further), and ``t_s`` may be ahead of
    the cycle's own time by the deadlines the loop skipped."""
    clock, slope = page.evaluate(
        """() => ["run-clock", "slope-now"].map(
            (id) => document.querySelector(`[data-testid=${id}]`).textContent)"""
    )
    t = float(clock.split(" / ")[0])
    shown = float(slope.rstrip("°"))
    cycle = load_cycle("slopes")
    near = cycle.slope_deg[(cycle.t_s >= t - 0.5) & (cycle.t_s <= t + 0.1)]
    assert near.size and any(abs(shown - float(s)) < 0.051 for s in near), (clock, slope)


def test_live_run_plots_grow_and_the_estop_button_ends_it(console: Console) -> None:
    console.upload_cycle("e2e-live-90s", 90.0)
    page, _ = console.page("operator")
    page.goto("/runs")
    form = page.locator("#new-run")
    form.get_by_label("Profile").select_option("20t")
    form.get_by_label("Cycle").select_option("e2e-live-90s")
    form.get_by_label("Bench parameters", exact=True).select_option("custom")
    form.get_by_role("textbox", name="Bench parameters as JSON").fill(json.dumps(COMBINED_BENCH))
    expect(form.get_by_label("realtime")).to_be_checked()
    form.get_by_role("button", name="Start run").click()
    expect(page).to_have_url(re.compile(r"/runs/\d+$"))
    run_id = int(page.url.rsplit("/", 1)[1])
    expect(page.get_by_test_id("run-state")).to_have_text("running", timeout=20_000)
    expect(page.get_by_test_id("run-conn")).to_have_text("live")
    first, second = grows(page)
    assert second > first > 0, (first, second)
    drawn = {name: trace_points(page, name) for name in FIG11}
    page.wait_for_timeout(1000)
    # every Fig. 11 view grows with it (the window is not full yet: nothing is thinned)
    for name, before in drawn.items():
        assert trace_points(page, name) > before > 0, name
    assert trace_points(page, "slope") > 0
    # the per-side figure draws live too, at its own lower rate
    expect(page.locator("#plot-sides")).to_be_visible()
    page.wait_for_function(
        """() => { const d = document.querySelector("#plot-sides");
            return d && d.data && d.data.length === 7 && d.data[1].x.length > 0; }"""
    )
    for name in SIDE_TRACES:
        assert trace_points(page, name, "#plot-sides") > 0, name
    expect(page.get_by_test_id("limit-status")).to_have_text(LIMIT_STATUS)
    expect(page.locator(".limits tbody tr")).to_have_count(5)
    expect(page.get_by_test_id("loop-stats")).to_be_visible()
    expect(page.get_by_test_id("run-clock")).to_contain_text("/ 90.0 s")
    check_slope_now(page)
    estop = page.get_by_role("button", name="E-STOP")
    expect(estop).to_be_visible()
    expect(estop).to_contain_text("Ctrl+Shift+X")
    # one element all along: a button rebuilt on each update would drop a click pressed
    # before the update and released after it
    button = page.locator("#estop-button").element_handle()
    for _ in range(2):  # two bench polls: the first one's update has been drawn
        with page.expect_response(lambda r: r.url.endswith("/api/benches")):
            pass
    assert page.evaluate(
        "(b) => b.isConnected && b === document.getElementById('estop-button')", button
    )
    shoot(page, "run_live")
    # the dashboard shows the bench running it, with the E-STOP on that page too
    dash = page.context.new_page()
    dash.goto("/")
    bench = dash.locator("[data-bench='sim-1']")
    expect(bench.get_by_test_id("bench-state")).to_have_text("running")
    expect(bench.get_by_role("link", name=f"Run {run_id}")).to_be_visible()
    expect(dash.get_by_role("button", name="E-STOP")).to_be_visible()
    shoot(dash, "dashboard")
    # a run queued behind it: the (non-emergency) Stop takes it off the queue
    r = console.api()(
        "POST", "/api/runs", json={"profile": "30t", "cycle": "e2e-live-90s", "pace": "fast"}
    )
    assert r.status_code == 201, r.text
    queued = r.json()["id"]
    dash.goto(f"/runs/{queued}")
    expect(dash.get_by_test_id("run-state")).to_have_text("queued")
    expect(dash.get_by_test_id("run-clock")).to_have_text("waiting for data")
    dash.get_by_role("button", name="Stop run").click()
    expect(dash.get_by_test_id("run-state")).to_have_text("aborted (operator)")
    dash.close()
    page.bring_to_front()
    estop.click()
    # the console says what the bench confirmed, not what was sent
    expect(page.locator(".toast").filter(has_text="e-stop confirmed")).to_contain_text(
        re.compile(r"sim-1: e-stop confirmed in \d+ ms \(estop\)")
    )
    expect(page.get_by_test_id("run-state")).to_have_text("aborted (e-stop)", timeout=20_000)
    expect(page.get_by_role("button", name="E-STOP")).to_be_hidden(timeout=10_000)
    expect(page.get_by_role("button", name="Stop run")).to_be_hidden()
    expect(
        page.get_by_role("heading", name=re.compile(r"^Report: aborted \(e-stop\)"))
    ).to_be_visible()
    shoot(page, "run_estop")
    run = console.api()("GET", f"/api/runs/{run_id}").json()
    assert (run["state"], run["reason"]) == ("aborted", "e-stop")


def test_reconnect_catches_up_and_the_shortcut_estops_without_websockets(
    console: Console,
) -> None:
    """The cycle is far longer than the test: on a loaded machine a 20 s one ended (cycle
    complete) before the shortcut was pressed, and the run was rightly not an e-stop."""
    console.upload_cycle("e2e-link-100s", 100.0)
    page, _ = console.page("operator")
    sockets: list[WebSocketRoute] = []
    link = {"up": True}

    def through(ws: WebSocketRoute) -> None:
        if not link["up"]:
            ws.close(code=1011, reason="test: network down")
            return
        ws.connect_to_server()
        sockets.append(ws)

    page.route_web_socket(re.compile(r"/ws/"), through)
    run = start_campaign(console, "e2e link campaign", "e2e-link-100s")
    # the dashboard follows the campaign in progress
    page.goto("/")
    card = page.get_by_test_id("campaigns")
    expect(card).to_contain_text("In progress: e2e link campaign")
    expect(card.get_by_role("progressbar")).not_to_have_attribute("aria-valuenow", "0")
    expect(card).to_contain_text(re.compile(r"Remaining\s*about"))
    shoot(page, "dashboard_campaign")
    card.get_by_role("link", name=f"Run {run['id']}").click()
    conn = page.get_by_test_id("run-conn")
    expect(page.get_by_test_id("run-state")).to_have_text("running", timeout=20_000)
    expect(conn).to_have_text("live")
    grows(page)
    # the link drops: the page says so, reconnects by itself and catches up (history)
    live_socket = next(ws for ws in sockets if f"/ws/runs/{run['id']}" in ws.url)
    before = window_samples(page)
    live_socket.close(code=4001, reason="test: dropped")
    expect(conn).not_to_have_text("live")
    expect(conn).to_have_text("live", timeout=10_000)
    page.wait_for_function(
        f"() => Number(document.querySelector('.strip').dataset.points) > {before}",
        timeout=10_000,
    )
    # the network goes: every websocket closes and stays closed
    link["up"] = False
    for ws in sockets:
        ws.close(code=4002, reason="test: network down")
    expect(conn).to_contain_text(re.compile("retrying|reconnecting"))
    expect(page.locator("#conn")).not_to_have_text("events: live")
    # the shortcut is a plain HTTP POST: the run still ends, and the page sees it by polling
    page.locator("body").press("Control+Shift+X")
    expect(page.get_by_test_id("run-state")).to_have_text("aborted (e-stop)", timeout=20_000)
    doc = console.api()("GET", f"/api/runs/{run['id']}").json()
    assert (doc["state"], doc["reason"]) == ("aborted", "e-stop")


def test_a_lost_history_is_filled_from_stored_data_and_stop_ends_the_run(
    console: Console,
) -> None:
    """A server that restarts during a run keeps no history of it (the 60 s a subscriber
    gets first live in memory): the page fills its window from the stored rows. Then the
    operator's (non-emergency) Stop ends the running run. The cycle is far longer than the
    test: on a loaded machine the Stop came 50 s into a 60 s one."""
    console.upload_cycle("e2e-backfill-100s", 100.0)
    call = console.api()
    r = call(
        "POST",
        "/api/runs",
        json={"profile": "20t", "cycle": "e2e-backfill-100s", "bench_parameters": COMBINED_BENCH},
    )
    assert r.status_code == 201, r.text
    run_id = r.json()["id"]
    page, _ = console.page("operator")
    sockets: list[WebSocketRoute] = []

    def through(ws: WebSocketRoute) -> None:
        ws.connect_to_server()
        sockets.append(ws)

    page.route_web_socket(re.compile(r"/ws/runs/"), through)
    page.goto(f"/runs/{run_id}")
    expect(page.get_by_test_id("run-state")).to_have_text("running", timeout=20_000)
    conn = page.get_by_test_id("run-conn")
    expect(conn).to_have_text("live")
    # at least 6 s of the run stored
    stored = (
        wait_for(
            lambda: max(0, call("GET", f"/api/runs/{run_id}").json()["stored_rows"] - 3000),
            "6 s of the run to be stored",
            timeout=30.0,
        )
        + 3000
    )
    # the server forgets the run's history, as a restarted one would (a dict pop: atomic
    # under the GIL, and the hub only ever looks the entry up), and the page's link drops
    console.server.ctx.hub.fanout.history.pop(run_id, None)
    for ws in sockets:
        ws.close(code=4001, reason="test: dropped")
    expect(conn).not_to_have_text("live")
    expect(conn).to_have_text("live", timeout=10_000)
    strip = page.locator(".strip")
    expect(strip).to_have_attribute("data-backfilled", re.compile(r"^[1-9]\d+$"))
    # the window starts at the run's start again, with about 50 samples a second of it
    page.wait_for_function(
        """() => { const d = document.querySelector('#plot-run').data;
            const left = d && d.find((t) => t.name === 'actual left');
            return left && left.x.length > 0 && left.x[0] < 0.5; }""",
        timeout=10_000,
    )
    assert window_samples(page) >= 0.8 * 50 * stored / 500
    # Stop (not E-STOP): a controlled stop of the running run
    page.get_by_role("button", name="Stop run").click()
    expect(page.get_by_test_id("run-state")).to_have_text("aborted (operator)", timeout=20_000)
    expect(page.get_by_role("heading", name=re.compile(r"^Report: aborted"))).to_be_visible()
    done = call("GET", f"/api/runs/{run_id}").json()
    assert (done["state"], done["reason"]) == ("aborted", "operator")


def test_an_open_loop_experiment_run_shows_the_dynamometer_command_and_its_torque(
    console: Console,
) -> None:
    """An open-loop experiment's run (here the identification's torque steps, queued as an
    identification job on a bench queues it) is no load emulation: live and from stored
    data its figure is each dynamometer's command against the torque its drive reports, and
    the shaft speeds; no load reference and no mu. Its PDF report is the experiment's."""
    steps = EXPERIMENTS[0]
    assert steps.name == "torque steps"
    server = console.server
    with transaction(server.ctx.sessions) as db:
        bench = db.scalars(select(Bench).where(Bench.name == "sim-1")).one()
        profile = db.scalars(select(Profile).where(Profile.name == "20t")).one()
        run = new_run(
            db,
            profile=profile,
            cycle=experiment_cycle(db, steps, 500.0),
            bench=bench,
            bench_parameters=bench_config(COMBINED_BENCH),
            pace=str(Pace.REALTIME),
            controller="speed-tracking",
            created_by="e2e",
            open_loop=steps.name,
        )
        run_id = run.id
    page, _ = console.page("operator")
    page.goto(f"/runs/{run_id}")
    expect(page.get_by_test_id("run-state")).to_have_text("running", timeout=20_000)
    names = ("command left", "reported left", "command right", "reported right")
    page.wait_for_function(
        """(names) => { const d = document.querySelector("#plot-run").data;
            return d && names.every((n) => { const t = d.find((x) => x.name === n);
                return t && t.x.length > 20; }); }""",
        arg=list(names),
        timeout=20_000,
    )
    for name in ("μ", "load reference", "actual load"):
        assert trace_points(page, name) == -1, name
    expect(page.locator("#plot-run")).to_have_attribute("aria-label", re.compile("open-loop"))
    expect(page.locator(".side-figure")).to_be_hidden()
    shoot(page, "run-experiment-live")
    # the schedule's largest step: 1.5 s at -6000 N m (driving the shafts forward)
    expect(page.get_by_test_id("run-state")).to_have_text("completed", timeout=60_000)
    expect(page.locator(".mode")).to_contain_text("from stored data", timeout=20_000)
    expect(page.get_by_role("heading", name="Open-loop experiment: torque steps")).to_be_visible()
    stored = page.evaluate(
        """() => Object.fromEntries(document.querySelector("#plot-run").data
            .map((t) => [t.name, t.y.filter((v) => v !== null)]))"""
    )
    assert "μ" not in stored and "load reference" not in stored
    assert min(stored["command left"]) == pytest.approx(-6000.0)
    # the drive reports the torque it was commanded (within its lag): about -6000 N m
    assert -6100.0 < min(stored["reported left"]) < -5700.0
    assert -6100.0 < min(stored["reported right"]) < -5700.0
    # the shafts spun up under the command (6000 N m for 1.5 s on about 570 kg m^2, less
    # the 2000 N m second after it and the friction: about 16 rad/s at the peak)
    assert 12.0 < max(stored["shaft left"]) < 20.0
    expect(page.locator(".side-figure")).to_be_hidden()
    expect(page.get_by_test_id("sides-not-recorded")).to_be_hidden()
    # no reference speed: the tracking-error limit is not watched, and the table says so
    tracking = page.locator(".limits tbody tr", has_text="Tracking error")
    expect(tracking).to_contain_text("not checked")
    expect(page.get_by_test_id("limit-unchecked")).to_have_text(
        "Tracking error is not checked on an open-loop experiment: it has no reference speed."
    )
    expect(page.locator(".limits tbody tr", has_text="Shaft speed")).to_contain_text(
        "within limits"
    )
    shoot(page, "run-experiment-stored")
    # its PDF report is the experiment's too, through the server's record of the run
    pdf = console.api()("GET", f"/api/runs/{run_id}/report.pdf")
    assert pdf.status_code == 200, pdf.text
    text = " ".join(p.extract_text() for p in pypdf.PdfReader(io.BytesIO(pdf.content)).pages)
    assert "Open-loop experiment: torque steps" in text and "Load emulation error" not in text
    # it emulates no load, so the run history does not offer it for comparison, and the
    # compare page leaves it out, saying why
    page.goto("/runs")
    box = page.get_by_label(f"Run {run_id} is an open-loop experiment: not compared")
    expect(box).to_be_disabled()
    page.goto(f"/compare?runs={run_id}")
    expect(page.get_by_test_id("compare-left-out")).to_contain_text(
        f"Not compared: run {run_id} (open-loop experiments"
    )
    expect(page.get_by_label(f"Compare run {run_id}")).to_have_count(0)
    expect(page.get_by_text("Choose two runs or more.")).to_be_visible()
