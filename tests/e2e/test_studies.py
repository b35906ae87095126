"""The Studies page: a 2-variant study submitted from the page runs on the server's local
cluster, its page shows the results table and the plot; a bad entry's 422 names it."""

from __future__ import annotations

import json
import re

from playwright.sync_api import expect

from tests.e2e.conftest import Console, shoot

STUDY = {
    "name": "e2e-mass",
    "base": {"profile": "20t", "cycle": "pivot", "bench": "paper"},
    "vary": [{"path": "profile.mass_kg", "values": [18000, 20000]}],
}


def test_submit_a_study_and_see_its_results(console: Console) -> None:
    page, guard = console.page("operator")
    page.goto("/studies")
    expect(page.get_by_role("heading", name="Studies", exact=True).first).to_be_visible()
    text = page.get_by_label("Study (JSON)")
    # a bad entry: the server's 422 names it, nothing runs
    guard.allowed_statuses.add(422)
    bad = {**STUDY, "vary": [{"path": "profile.no_such_field", "values": [1, 2]}]}
    text.fill(json.dumps(bad))
    page.get_by_role("button", name="Run study").click()
    expect(page.get_by_test_id("study-error")).to_contain_text("vary[0] (profile.no_such_field)")
    expect(page).to_have_url(re.compile(r"/studies$"))
    # the good one: its page follows its progress to the table and the plot
    text.fill(json.dumps(STUDY))
    page.get_by_role("button", name="Run study").click()
    expect(page).to_have_url(re.compile(r"/studies/[0-9a-f]+$"))
    expect(page.locator("h1 .badge")).to_have_text("finished", timeout=120_000)
    rows = page.get_by_test_id("study-rows").locator("tbody tr")
    expect(rows).to_have_count(2)
    expect(rows.nth(0)).to_contain_text("18000")
    expect(rows.nth(1)).to_contain_text("20000")
    expect(rows.nth(0)).to_contain_text("completed")
    expect(page.locator("#study-plot-0 .scatterlayer .point").first).to_be_attached()
    expect(page.get_by_role("link", name="Download CSV")).to_have_attribute(
        "href", re.compile(r"/results\.csv$")
    )
    shoot(page, "study")
    # a viewer sees the study in the list, and no form to submit one
    viewer, _ = console.page("viewer")
    viewer.goto("/studies")
    expect(viewer.get_by_test_id("study-table")).to_contain_text("e2e-mass")
    expect(viewer.get_by_label("Study (JSON)")).to_have_count(0)
