"""A bench's page: an operator runs a full verification, a daily check and an
identification on the simulated bench and sees each check's verdict and values, when the
next ones are due, the certificate, the identified values and the measured against fitted
speed; a viewer sees the results but no buttons."""

from __future__ import annotations

import re
import time
from typing import Any

from playwright.sync_api import Page, expect

from tests.e2e.conftest import Console, shoot

BENCH = "sim-1"
JOB_TIMEOUT_MS = 180_000  # an identification on a small shared machine


def api_job(console: Console, job_id: int, timeout_s: float = 180.0) -> dict[str, Any]:
    get = console.api("viewer")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job: dict[str, Any] = get("GET", f"/api/jobs/{job_id}").json()
        if job["state"] in ("completed", "failed"):
            return job
        time.sleep(0.3)
    raise AssertionError(f"job {job_id} did not end")


def job_ended(page: Page) -> None:
    """The job status line says the job ended (it showed it queued or running first)."""
    status = page.get_by_test_id("job-status").locator("[data-job]")
    expect(status).to_have_attribute(
        "data-state", re.compile("completed|failed"), timeout=JOB_TIMEOUT_MS
    )
    expect(status).to_have_attribute("data-state", "completed")


def test_an_operator_verifies_and_identifies_the_bench(console: Console) -> None:
    page, _ = console.page("operator")
    page.goto("/benches")
    page.locator(f"[data-bench='{BENCH}']").get_by_role(
        "link", name="Verification and identification"
    ).click()
    expect(page.get_by_role("heading", name=f"Bench {BENCH}", exact=True)).to_be_visible()
    expect(page.get_by_role("navigation").get_by_role("link", name="Benches")).to_have_attribute(
        "aria-current", "page"
    )
    # the choices come from the server: its profiles and bench parameter sets
    expect(page.get_by_label("Profile")).to_have_value("30t")
    expect(page.get_by_label("Bench parameters")).to_have_value("combined")

    page.get_by_role("button", name="Full verification").click()
    status = page.get_by_test_id("job-status")
    expect(status).to_contain_text("Full verification (job")
    expect(page.get_by_role("button", name="Identify")).to_be_disabled()  # one at a time
    job_ended(page)
    expect(page.get_by_role("button", name="Identify")).to_be_enabled()
    checks = page.get_by_test_id("checks").locator("tbody tr")
    expect(checks).to_have_count(7)
    # combined's controller model lacks the bench's friction: the parasitic loss fails
    parasitic = checks.filter(has_text="parasitic loss")
    expect(parasitic.locator(".badge")).to_have_text("FAIL")
    expect(parasitic).to_contain_text(re.compile(r"± 9(\.0+)? N"))
    speed = checks.filter(has_text="speed accuracy")
    expect(speed.locator(".badge")).to_have_text("PASS")
    expect(speed).to_contain_text("m/s")
    expect(page.get_by_test_id("last-verification").locator(".badge").first).to_have_text("FAIL")
    # a failed full verification is no passed one: both still due
    expect(page.get_by_test_id("bench-due").locator("[data-due='never']")).to_have_count(2)
    link = page.get_by_test_id("last-verification").get_by_role("link", name="Certificate (PDF)")
    href = link.get_attribute("href")
    assert href is not None and href.endswith("/certificate.pdf")
    pdf = page.context.request.get(href)
    assert pdf.status == 200 and pdf.body().startswith(b"%PDF")
    history = page.get_by_test_id("verification-history").locator("tbody tr")
    expect(history.first).to_contain_text("Full verification")

    # a daily check passes: the next one is due in a day
    page.get_by_role("button", name="Daily check").click()
    expect(status).to_contain_text("Daily check (job")
    job_ended(page)
    expect(status.locator(".badge.pass")).to_have_text("PASS")
    expect(page.get_by_test_id("verification-history").locator("tbody tr")).to_have_count(
        history.count()
    )
    expect(page.get_by_test_id("checks").locator("tbody tr")).to_have_count(1)
    due = page.get_by_test_id("bench-due")
    expect(due.locator("[data-due='due']")).to_have_count(1)
    expect(due.locator("[data-due='never']")).to_have_count(1)

    page.get_by_role("button", name="Identify").click()
    expect(status).to_contain_text("Identification (job")
    job_ended(page)
    ident = page.get_by_test_id("last-identification")
    expect(ident).to_contain_text(f"saved as bench parameter set {BENCH}-identified")
    rows = ident.get_by_test_id("identified").locator("tbody tr")
    expect(rows.filter(has_text="inertia")).to_contain_text("kg·m²")
    expect(rows.filter(has_text="inertia")).to_contain_text("±")
    expect(rows.filter(has_text="command delay")).to_contain_text("samples")
    expect(rows).to_have_count(5)
    figure = ident.locator(".plot").first
    expect(figure.locator(".main-svg").first).to_be_visible()
    names = page.evaluate(
        """(sel) => document.querySelector(sel).data.map((t) => [t.name, t.x.length])""",
        "#ident-plot-0",
    )
    assert [n for n, _ in names] == [
        "measured left",
        "fitted left",
        "measured right",
        "fitted right",
    ]
    assert all(points > 10 for _, points in names)
    # the identified set is chosen for the bench's next check, now and when the page opens
    expect(page.get_by_label("Bench parameters")).to_have_value(f"{BENCH}-identified")
    page.reload()
    expect(page.get_by_label("Bench parameters")).to_have_value(f"{BENCH}-identified")
    expect(page.locator("#ident-plot-0 .main-svg").first).to_be_visible()
    shoot(page, "bench")
    page.locator("#ident-plot-0").scroll_into_view_if_needed()
    shoot(page, "bench_identification")


def test_a_viewer_sees_the_results_but_no_buttons(console: Console) -> None:
    r = console.api("operator")(
        "POST", f"/api/benches/{BENCH}/verify", json={"profile": "20t", "daily": True}
    )
    assert r.status_code == 201, r.text
    job = api_job(console, r.json()["job_id"])
    assert job["state"] == "completed", job["detail"]
    page, _ = console.page("viewer")
    page.goto(f"/benches/{BENCH}")
    expect(page.get_by_role("heading", name=f"Bench {BENCH}", exact=True)).to_be_visible()
    expect(page.get_by_test_id("checks").locator("tbody tr")).to_have_count(1)
    expect(page.get_by_test_id("last-verification")).to_contain_text(f"job {job['id']}")
    expect(
        page.get_by_test_id("last-verification").get_by_role("link", name="Certificate (PDF)")
    ).to_be_visible()
    for name in ("Daily check", "Full verification", "Identify"):
        assert page.get_by_role("button", name=name).count() == 0, name
    assert page.get_by_label("Profile").count() == 0
