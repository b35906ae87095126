"""Campaigns from the console: a schedule built there, and group 1 of the seeded Table 2,
each started fast on the bench; their runs' reports and downloads."""

from __future__ import annotations

import re
from pathlib import Path

from asammdf import MDF
from playwright.sync_api import expect
from pypdf import PdfReader

from tests.e2e.conftest import FIG11, Console, shoot, wait_points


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
    for trace in (*FIG11, "slope"):
        assert wait_points(page, trace, 1001) >= 1001, trace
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


def test_table2_group1_fast_its_report_and_every_download(console: Console) -> None:
    """The seeded Table 2 schedule, group 1 only (20 t, 100 s straight line), fast."""
    page, _ = console.page("operator")
    page.goto("/schedules")
    expect(page.get_by_role("heading", name="Schedule: Table 2 (paper)")).to_be_visible()
    summary = page.get_by_test_id("start-summary")
    expect(summary).to_contain_text("3 groups, 3 runs, 5 min 00 s of cycle time")
    page.get_by_label(re.compile(r"^2\. Group 2")).uncheck()
    page.get_by_label(re.compile(r"^3\. Group 3")).uncheck()
    expect(summary).to_contain_text("1 group, 1 run, 1 min 40 s of cycle time")
    page.get_by_label("fast").check()
    page.get_by_role("button", name="Start schedule").click()
    status = page.get_by_role("status").filter(has_text="queued: runs")
    expect(status).to_contain_text(re.compile(r"Campaign \d+ queued: runs \d+\.$"))
    run_link = status.get_by_role("link")
    run_id = int(run_link.inner_text())
    run_link.click()
    expect(page).to_have_url(re.compile(rf"/runs/{run_id}$"))
    expect(page.locator("dl.meta")).to_contain_text("Table 2 (paper) · Group 1: 20 t")
    # fast pace runs the full 500 Hz loop without waiting for the clock: about a minute here
    expect(page.get_by_test_id("run-state")).to_have_text("completed", timeout=300_000)
    run = console.api()("GET", f"/api/runs/{run_id}").json()
    assert (run["profile"], run["cycle"], run["pace"]) == ("20t", "straight", "fast")
    expect(page.get_by_role("heading", name=re.compile(r"^Report: completed"))).to_be_visible()
    verdict = "PASS" if run["passed"] else "FAIL"
    expect(page.locator(".run-state .badge")).to_contain_text(["completed", verdict])
    # the stored view: the whole 100 s, decimated to at most 4000 points a trace
    assert 3000 <= wait_points(page, "actual left", 3000) <= 4000
    # the ramp to the safe state after the cycle's 100 s is shaded: it is no emulation
    stop_from = float(page.locator("#plot-run").get_attribute("data-stop-from") or "nan")
    assert 99.9 <= stop_from <= 100.0
    downloads = {}
    for link, suffix in (
        ("Report (PDF)", "pdf"),
        ("All samples (CSV)", "csv"),
        ("ASAM MDF4 (.mf4)", "mf4"),
    ):
        with page.expect_download() as info:
            page.get_by_role("link", name=link).click()
        assert info.value.suggested_filename == f"run-{run_id}.{suffix}"
        downloads[suffix] = Path(info.value.path())
    pdf = PdfReader(downloads["pdf"])
    text = "\n".join(p.extract_text() for p in pdf.pages)
    assert "Group 1: 20 t" in text and "Table 2 (paper)" in text
    rows = run["stored_rows"]
    assert rows >= 50_001  # 100 s at 500 Hz, and the ramp to the safe state
    with downloads["csv"].open() as f:
        header = f.readline().rstrip("\n").split(",")
        assert {"t_s", "omega_act_l_rad_s", "mu_pct"} <= set(header)
        assert sum(1 for _ in f) == rows
    with MDF(downloads["mf4"]) as mdf:
        left = mdf.get("omega_act_l_rad_s")
        assert len(left.samples) == rows
        assert left.unit == "rad/s"
