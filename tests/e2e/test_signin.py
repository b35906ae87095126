"""Signing in with the form, who is signed in on every page, and what a viewer may not do."""

from __future__ import annotations

from playwright.sync_api import expect

from tests.e2e.conftest import PASSWORD, Console, shoot


def test_sign_in_with_the_form_by_keyboard(console: Console) -> None:
    admin = console.api("admin")
    r = admin(
        "POST",
        "/api/users",
        json={"username": "sam.e2e", "password": PASSWORD, "role": "operator"},
    )
    assert r.status_code == 201, r.text
    page, guard = console.page(role=None)
    guard.allowed_statuses.add(401)  # GET /api/auth/me before signing in
    page.goto("/runs")
    expect(page.get_by_role("heading", name="Sign in to DDTV Bench")).to_be_visible()
    expect(page.locator("#who")).to_contain_text("not signed in")
    shoot(page, "signin")
    # keyboard only: the username field has the focus; Tab to the password, Enter submits
    expect(page.get_by_label("Username")).to_be_focused()
    page.keyboard.type("sam.e2e")
    page.keyboard.press("Tab")
    page.keyboard.type(PASSWORD)
    page.keyboard.press("Enter")
    expect(page.get_by_test_id("who")).to_have_text("Signed in as sam.e2e")
    expect(page.get_by_test_id("role")).to_have_text("operator")
    # the page asked for before signing in is shown
    expect(page.get_by_role("heading", name="Runs", exact=True)).to_be_visible()
    for link in ("Profiles", "Cycles", "Schedules", "Dashboard"):
        page.get_by_role("link", name=link, exact=True).click()
        expect(page.get_by_test_id("who")).to_have_text("Signed in as sam.e2e")
        expect(page.get_by_role("link", name=link, exact=True)).to_have_attribute(
            "aria-current", "page"
        )
    # the focus is visible: an outline on the focused link
    # the navigation's link (a page may have a "Runs" link of its own: a schedule's
    # campaigns, when the shared server has one)
    nav = page.get_by_role("navigation", name="Main")
    nav.get_by_role("link", name="Runs", exact=True).focus()
    page.keyboard.press("Shift+Tab")
    page.keyboard.press("Tab")
    outline = page.evaluate("() => getComputedStyle(document.activeElement).outlineStyle")
    assert outline not in ("none", "")
    page.get_by_role("button", name="Sign out").click()
    expect(page.get_by_role("heading", name="Sign in to DDTV Bench")).to_be_visible()
    expect(page.locator("#who")).to_contain_text("not signed in")


def test_a_viewer_cannot_start_a_run(console: Console) -> None:
    page, _ = console.page(role="viewer")
    page.goto("/schedules")
    expect(page.get_by_role("heading", name="Schedule: Table 2 (paper)")).to_be_visible()
    expect(page.get_by_test_id("role")).to_have_text("viewer")
    expect(page.get_by_text("Viewers can look but not edit or start.")).to_be_visible()
    assert page.get_by_role("button", name="Start schedule").count() == 0
    assert page.get_by_role("button", name="Save schedule").count() == 0
    shoot(page, "schedules_viewer")
    nav = page.get_by_role("navigation", name="Main")
    nav.get_by_role("link", name="Runs", exact=True).click()
    expect(page.get_by_role("heading", name="History")).to_be_visible()
    assert page.get_by_role("button", name="Start run").count() == 0
    assert "null" not in page.locator("main").inner_text()  # no form, and nothing in its place
    nav.get_by_role("link", name="Dashboard", exact=True).click()
    expect(page.get_by_role("heading", name="Benches")).to_be_visible()
    assert page.get_by_role("link", name="Start a schedule…").count() == 0
    nav.get_by_role("link", name="Profiles", exact=True).click()
    expect(page.get_by_test_id("eri-total")).to_contain_text("Total")
    assert page.get_by_role("button", name="New profile").count() == 0
    assert page.get_by_role("button", name="Save as version 2").count() == 0
    # and the API refuses, with the viewer's own session cookie
    request = page.context.request
    run = request.post("/api/runs", data={"profile": "20t", "cycle": "straight", "pace": "fast"})
    assert run.status == 403, run.text()
    start = request.post("/api/schedules/1/start", data={"pace": "fast"})
    assert start.status == 403, start.text()
    runs = console.api("viewer")("GET", "/api/runs?limit=1000").json()
    assert not [r for r in runs if r["created_by"] == "vera"]


def test_the_first_start_link_signs_in_once(console: Console) -> None:
    secret = console.server.ctx.signin_secret
    assert secret is not None, "a fresh server prints a first-admin sign-in link"
    link = f"/signin?token={secret}"
    page, _ = console.page(role=None)
    page.goto(link)
    expect(page).to_have_url(f"{console.url}/")
    expect(page.get_by_test_id("who")).to_have_text("Signed in as admin")
    expect(page.get_by_test_id("role")).to_have_text("admin")
    expect(page.get_by_role("heading", name="Benches")).to_be_visible()
    # spent: the same link in another browser is refused, with a page that says what to do
    other, guard = console.page(role=None)
    guard.allowed_statuses.add(401)
    response = other.goto(link)
    assert response is not None and response.status == 401
    expect(other.get_by_role("heading", name="This sign-in link is not valid")).to_be_visible()
    other.get_by_role("link", name="Sign in with your username and password").click()
    expect(other.get_by_role("heading", name="Sign in to DDTV Bench")).to_be_visible()
