"""A realtime run watched live: the plots grow, the websocket comes back by itself and catches
up, and the E-STOP (button, or keyboard with the websockets down) ends the run."""

from __future__ import annotations

import json
import re
from typing import Any

from playwright.sync_api import Page, WebSocketRoute, expect

from tests.e2e.conftest import Console, plot_points, shoot

# The worker runs as a thread of the test process, next to uvicorn and Playwright, on a
# small shared machine. Under that load a realtime loop misses ticks, and the combined
# bench's safety does its job: the 50 ms feedback timeout (a fault e-stop) or the command
# slope limit (a limit e-stop) ends the run within its first second. These runs are about
# the console, so the bench gets watchdogs and those two limits loose enough to keep going
# until the test stops it; a late loop can still raise a tracking error warning, which the
# page shows.
TOLERANT = {
    "base": "combined",
    "safety": {
        "feedback_timeout_s": 1.0,
        "drive_watchdog_s": 1.0,
        "overrun_limit": 450,
        "overrun_window": 500,
    },
    "limits": {
        "tracking_error_rad_s": {"warn": 0.5, "stop": 20.0, "estop": 50.0},
        "command_slope_nm_s": {"warn": None, "stop": None, "estop": 1e12},
    },
}
LIMIT_STATUS = re.compile(r"^(All limits OK|Limit warn raised)$")
SPEED = "#plot-speed"


def grows(page: Page, selector: str, trace: int = 1, wait_ms: int = 1500) -> tuple[int, int]:
    """Points in the trace now and ``wait_ms`` later (both read from plotly's ``.data``)."""
    page.wait_for_function(
        """([sel, i]) => { const d = document.querySelector(sel);
            return d && d.data && d.data[i] && d.data[i].x.length > 0; }""",
        arg=[selector, trace],
        timeout=20_000,
    )
    before = plot_points(page, selector, trace)
    page.wait_for_timeout(wait_ms)
    return before, plot_points(page, selector, trace)


def start_campaign(console: Console, name: str, cycle: str) -> dict[str, Any]:
    """A one-group schedule of ``cycle`` started realtime; its run."""
    call = console.api()
    group = {
        "name": "realtime group",
        "profile": "20t",
        "cycle": cycle,
        "bench_parameters": TOLERANT,
        "criteria": [{"metric": "mu.filtered.within_5pct", "op": ">=", "threshold": 0.9}],
    }
    r = call("POST", "/api/schedules", json={"name": name, "groups": [group]})
    assert r.status_code == 201, r.text
    r = call("POST", f"/api/schedules/{r.json()['id']}/start", json={"pace": "realtime"})
    assert r.status_code == 201, r.text
    doc: dict[str, Any] = call("GET", f"/api/runs/{r.json()['run_ids'][0]}").json()
    return doc


def test_live_run_plots_grow_and_the_estop_button_ends_it(console: Console) -> None:
    console.upload_cycle("e2e-live-20s", 20.0)
    page, _ = console.page("operator")
    page.goto("/runs")
    form = page.locator("#new-run")
    form.get_by_label("Profile").select_option("20t")
    form.get_by_label("Cycle").select_option("e2e-live-20s")
    form.get_by_label("Bench parameters", exact=True).select_option("custom")
    form.get_by_role("textbox", name="Bench parameters as JSON").fill(json.dumps(TOLERANT))
    expect(form.get_by_label("realtime")).to_be_checked()
    form.get_by_role("button", name="Start run").click()
    expect(page).to_have_url(re.compile(r"/runs/\d+$"))
    run_id = int(page.url.rsplit("/", 1)[1])
    expect(page.get_by_test_id("run-state")).to_have_text("running", timeout=20_000)
    expect(page.get_by_test_id("run-conn")).to_have_text("live")
    first, second = grows(page, SPEED)
    assert second > first > 0, (first, second)
    third = plot_points(page, SPEED, 1)
    page.wait_for_timeout(1000)
    assert plot_points(page, SPEED, 1) > third
    # the other Fig. 11 views grow with it
    for selector, trace in (("#plot-torque", 1), ("#plot-mu", 0), ("#plot-slope", 0)):
        assert plot_points(page, selector, trace) > 0
    expect(page.get_by_test_id("limit-status")).to_have_text(LIMIT_STATUS)
    expect(page.locator(".limits tbody tr")).to_have_count(5)
    expect(page.get_by_test_id("loop-stats")).to_be_visible()
    expect(page.get_by_test_id("slope-now")).to_have_text("4.0°")
    expect(page.get_by_test_id("run-clock")).to_contain_text("/ 20.0 s")
    estop = page.get_by_role("button", name="E-STOP")
    expect(estop).to_be_visible()
    expect(estop).to_contain_text("Ctrl+Shift+X")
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
        "POST", "/api/runs", json={"profile": "30t", "cycle": "e2e-live-20s", "pace": "fast"}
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
    console.upload_cycle("e2e-link-20s", 20.0)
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
    run = start_campaign(console, "e2e link campaign", "e2e-link-20s")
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
    grows(page, SPEED)
    # the link drops: the page says so, reconnects by itself and catches up (history)
    live_socket = next(ws for ws in sockets if f"/ws/runs/{run['id']}" in ws.url)
    before = plot_points(page, SPEED, 1)
    live_socket.close(code=4001, reason="test: dropped")
    expect(conn).not_to_have_text("live")
    expect(conn).to_have_text("live", timeout=10_000)
    page.wait_for_function(
        f"() => document.querySelector('{SPEED}').data[1].x.length > {before}", timeout=10_000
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
