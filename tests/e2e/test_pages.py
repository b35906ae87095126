"""The other pages with data in them: run history and its filters, compare, model validation
with an upload of recorded data, cycles with an upload the server refuses and one it takes,
benches; every page fits 1280x800 and a wall display."""

from __future__ import annotations

import re
from typing import Any

from playwright.sync_api import expect

from tests.e2e.conftest import Console, csv_file, no_horizontal_overflow, plot_points, shoot
from tests.server.conftest import cycle_csv, wait_run

PAGES = (
    ("Dashboard", "Dashboard"),
    ("Runs", "Runs"),
    ("Profiles", "Vehicle profiles"),
    ("Cycles", "Driving cycles"),
    ("Schedules", "Schedules"),
    ("Benches", "Benches"),
    ("Compare", "Compare runs"),
    ("Validation", "Model validation"),
)


def fast_runs(console: Console, cycle: str, profiles: tuple[str, ...]) -> list[dict[str, Any]]:
    post = console.api()
    ids = []
    for profile in profiles:
        r = post("POST", "/api/runs", json={"profile": profile, "cycle": cycle, "pace": "fast"})
        assert r.status_code == 201, r.text
        ids.append(r.json()["id"])
    return [wait_run(console.server, i, ("completed", "aborted", "failed")) for i in ids]


def test_history_compare_and_model_validation(console: Console) -> None:
    console.upload_cycle("e2e-pages-2s", 2.0)
    a, b = fast_runs(console, "e2e-pages-2s", ("20t", "30t"))
    assert a["state"] == b["state"] == "completed"
    page, _ = console.page("operator")
    page.goto("/runs")
    table = page.get_by_test_id("run-table")
    history = page.get_by_test_id("run-history")

    def apply_filters(button: str = "Apply filters") -> None:
        page.get_by_role("button", name=button).click()
        expect(history).to_have_attribute("aria-busy", "false")

    expect(table.locator(f"tr[data-run='{a['id']}']")).to_be_visible()
    # filters: profile 30t keeps run b only; a date range of today keeps both
    page.get_by_label("Profile", exact=True).first.select_option("30t")
    page.get_by_label("State").select_option("completed")
    apply_filters()
    expect(table.locator(f"tr[data-run='{b['id']}']")).to_be_visible()
    expect(table.locator(f"tr[data-run='{a['id']}']")).to_have_count(0)
    expect(page).to_have_url(re.compile(r"profile=30t"))
    apply_filters("Clear")
    expect(table.locator(f"tr[data-run='{a['id']}']")).to_be_visible()
    # the browser's own calendar day: the page turns it into a range of local time
    today = page.evaluate("() => new Date().toLocaleDateString('en-CA')")
    page.get_by_label("From (date)").fill(today)
    page.get_by_label("To (date)").fill(today)
    apply_filters()
    expect(table.locator(f"tr[data-run='{b['id']}']")).to_be_visible()
    for run in (a, b):
        page.get_by_label(f"Select run {run['id']} to compare").check()
    compare_button = page.get_by_role("button", name=re.compile(r"^Compare selected"))
    expect(compare_button).to_have_text("Compare selected (2)")
    # a reload of the list keeps what is still listed ticked, and drops what is not
    page.get_by_label("Profile", exact=True).first.select_option("30t")
    apply_filters()
    expect(compare_button).to_have_text("Compare selected (1)")
    expect(compare_button).to_be_disabled()
    expect(page.get_by_label(f"Select run {b['id']} to compare")).to_be_checked()
    page.get_by_label("Profile", exact=True).first.select_option(value="")
    apply_filters()
    expect(page.get_by_label(f"Select run {a['id']} to compare")).not_to_be_checked()
    page.get_by_label(f"Select run {a['id']} to compare").check()
    expect(compare_button).to_have_text("Compare selected (2)")
    shoot(page, "runs")
    page.get_by_role("button", name="Compare selected (2)").click()
    expect(page).to_have_url(re.compile(rf"/compare\?runs={a['id']}%2C{b['id']}$"))
    compare = page.get_by_test_id("compare-table")
    expect(compare.get_by_role("link", name=f"Run {b['id']}")).to_be_visible()
    expect(compare).to_contain_text("μ filtered within ±2 %")
    expect(compare).to_contain_text("30t v1")
    # two runs overlaid: one μ trace each, on the same axes
    page.wait_for_function(
        "() => document.querySelector('[data-testid=compare-mu]').data?.length === 2"
    )
    assert plot_points(page, "[data-testid=compare-mu]", 1) > 1000
    shoot(page, "compare")
    page.goto(f"/validation?run={a['id']}")
    metrics = page.get_by_test_id("validation-metrics")
    expect(metrics).to_contain_text("km/h", timeout=30_000)
    assert plot_points(page, "[data-testid=validation-left]", 0) > 100
    assert plot_points(page, "[data-testid=validation-right]", 1) > 100
    shoot(page, "validation")
    # a recording made elsewhere: a run's own CSV has every column a recording needs
    csv = console.api("viewer")("GET", f"/api/runs/{a['id']}/report.csv").content
    page.get_by_label("File", exact=True).set_input_files(csv_file("bench-recording.csv", csv))
    page.get_by_label("Profile").select_option("20t")
    page.get_by_role("button", name="Upload and validate").click()
    expect(
        page.get_by_role("heading", name=re.compile("recording \\d+ \\(bench-recording"))
    ).to_be_visible(timeout=30_000)
    expect(metrics).to_contain_text("km/h")


def test_cycles_upload_with_the_servers_errors_and_preview(console: Console) -> None:
    page, guard = console.page("operator")
    guard.allowed_statuses.add(422)
    page.goto("/cycles")
    expect(page.locator("[data-cycle='slopes']")).to_be_visible()
    form = page.locator("#cycle-upload")  # the CSV upload (the GPX upload is beside it)
    form.get_by_label("Name").fill("e2e bad cycle")
    bad = b"t_s,slope_deg,v_target_kmh\n0,0,10\n0.002,0,abc\n"
    form.get_by_label("CSV file").set_input_files(csv_file("bad.csv", bad))
    form.get_by_role("button", name="Upload").click()
    error = form.locator("[data-path='file'] ~ .field-error")
    expect(error).to_contain_text("row 3: not a number")
    form.get_by_label("CSV file").set_input_files(csv_file("bad.csv", b"t_s,slope,v\n0,0,1\n"))
    form.get_by_role("button", name="Upload").click()
    expect(error).to_contain_text("slope: unknown column")
    form.get_by_label("Name").fill("bad name!")
    form.get_by_label("CSV file").set_input_files(csv_file("c.csv", cycle_csv(3.0)))
    form.get_by_role("button", name="Upload").click()
    expect(form.locator("[data-path='name'] ~ .field-error")).to_contain_text(
        "should match pattern"
    )
    form.get_by_label("Name").fill("e2e uploaded 3s")
    form.get_by_role("button", name="Upload").click()
    expect(page.locator("[data-cycle='e2e uploaded 3s']")).to_be_visible()
    expect(page.get_by_role("heading", name="Preview: e2e uploaded 3s")).to_be_visible()
    page.wait_for_function(
        "() => document.querySelector('[data-testid=cycle-preview]').data?.[0]?.x.length > 100"
    )
    names = page.evaluate(
        "() => document.querySelector('[data-testid=cycle-preview]').data.map(t => t.name)"
    )
    assert names == ["target speed", "slope"]
    page.locator("[data-cycle='slopes']").get_by_role("button", name="Preview").click()
    expect(page.get_by_role("heading", name="Preview: slopes")).to_be_visible()
    shoot(page, "cycles")


def test_every_page_fits_the_screen_and_a_wall_display(console: Console) -> None:
    page, _ = console.page("admin")
    page.goto("/")
    for label, heading in PAGES:
        page.get_by_role("navigation").get_by_role("link", name=label, exact=True).click()
        expect(page.locator("main h1").first).to_have_text(heading)
        expect(page.get_by_test_id("role")).to_have_text("admin")
        page.wait_for_load_state("networkidle")
        assert no_horizontal_overflow(page), f"{label} scrolls sideways at 1280x800"
        if label == "Benches":
            expect(page.locator("[data-bench='sim-1']")).to_contain_text("connected")
            shoot(page, "benches")
    wall, _ = console.page("viewer", viewport={"width": 2560, "height": 1440})
    wall.goto("/")
    size = wall.evaluate("() => parseFloat(getComputedStyle(document.documentElement).fontSize)")
    assert size >= 20  # larger type, to be read from across the room
    for label, heading in PAGES[:3]:
        wall.get_by_role("navigation").get_by_role("link", name=label, exact=True).click()
        expect(wall.locator("main h1").first).to_have_text(heading)
        assert no_horizontal_overflow(wall), f"{label} scrolls sideways on a wall display"
