"""A schedule built in the console, started fast on the bench, its run's report and PDF."""

from __future__ import annotations

import re
from pathlib import Path

from playwright.sync_api import expect

from tests.e2e.conftest import Console, plot_points, shoot


def test_build_a_schedule_start_it_fast_and_download_the_report(console: Console) -> None:
    console.upload_cycle("e2e-campaign-2s", 2.0)
    page, _ = console.page("operator")
    page.goto("/schedules")
    # the seeded Table 2 is there, with its three groups
    expect(page.get_by_role("heading", name="Schedule: Table 2 (paper)")).to_be_visible()
    expect(page.locator(".group-card[data-group]")).to_have_count(3)
    page.get_by_role("button", name="New schedule").click()
    expect(page.get_by_role("heading", name="New schedule")).to_be_visible()
    page.get_by_label("Name", exact=True).fill("e2e group 1 short")
    page.get_by_label("Group name").fill("Group 1: 20 t, 2 s of the slopes cycle")
    page.get_by_label("Profile").select_option("20t")
    page.get_by_label("Cycle").select_option("e2e-campaign-2s")
    page.get_by_label("Repetitions").fill("1")
    expect(page.get_by_label("Metric")).to_have_value("mu.filtered.within_2pct")
    page.get_by_label("Threshold").fill("0.5")
    page.get_by_role("button", name="Create schedule").click()
    expect(page.get_by_role("heading", name="Schedule: e2e group 1 short")).to_be_visible()
    page.get_by_label("fast").check()
    page.get_by_role("button", name="Start schedule").click()
    status = page.get_by_role("status").filter(has_text="queued: runs")
    expect(status).to_contain_text(re.compile(r"Campaign \d+ queued"))
    run_link = status.get_by_role("link").first
    run_id = int(run_link.inner_text())
    campaign = page.get_by_test_id("schedule-campaigns")
    expect(campaign.get_by_test_id("campaign-progress")).to_contain_text("100.0 %", timeout=60_000)
    shoot(page, "schedules")
    run_link.click()
    expect(page).to_have_url(re.compile(rf"/runs/{run_id}$"))
    expect(page.get_by_test_id("run-state")).to_have_text("completed", timeout=60_000)
    expect(page.get_by_role("heading", name=re.compile(r"^Report: completed"))).to_be_visible()
    expect(page.get_by_test_id("mu-table")).to_contain_text("within ±2 %")
    expect(page.locator(".run-state .badge.pass")).to_have_text("PASS")
    # the whole run from stored data: at least the cycle's 1001 samples (500 Hz, 2 s)
    assert plot_points(page, "#plot-speed", 1) >= 1001
    assert plot_points(page, "#plot-mu") >= 1001
    shoot(page, "run_report")
    with page.expect_download() as info:
        page.get_by_role("link", name="Report (PDF)").click()
    pdf = info.value
    assert pdf.suggested_filename == f"run-{run_id}.pdf"
    data = Path(pdf.path()).read_bytes()
    assert data.startswith(b"%PDF")
    assert len(data) > 10_000
    run = console.api()("GET", f"/api/runs/{run_id}").json()
    assert run["schedule"] == "e2e group 1 short"
    assert run["pace"] == "fast"
    assert run["passed"] is True
