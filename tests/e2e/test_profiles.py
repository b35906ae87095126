"""Vehicle profiles: create one, its ERI breakdown as you type, a refused value at its field."""

from __future__ import annotations

import re

from playwright.sync_api import expect

from tests.e2e.conftest import Console, shoot


def test_create_a_profile_and_see_its_eri(console: Console) -> None:
    page, guard = console.page("operator")
    guard.allowed_statuses.add(422)  # the refused field value, on purpose
    page.goto("/profiles")
    page.get_by_role("button", name="New profile").click()
    expect(page.get_by_role("heading", name="New profile")).to_be_visible()
    page.get_by_label("Name").fill("e2e-25t")
    total = page.get_by_test_id("eri-total")
    expect(total).to_contain_text("Total 1,959.3 kg·m²")  # a copy of 20t to start from
    page.get_by_label("Mass (kg)").fill("25000")
    # eq. (13): the body term grows with (m - 2 m_track) R^2 = 5000 kg x 0.286^2 m^2
    expect(total).to_contain_text("Total 2,368.3 kg·m²")
    bars = page.evaluate("() => document.querySelector('[data-testid=eri-chart]').data[0].y")
    assert bars == [
        "Body",
        "Track front run (×2)",
        "Track upper run (×2)",
        "Track rear run (×2)",
        "Track lower run (×2)",
        "Road wheels (×2)",
    ]
    # a value the server refuses: its message appears next to that field, only there
    front = page.get_by_label("Front run (kg)")
    front.fill("-5")
    message = page.locator("#p-track-front_kg-error")
    expect(message).to_be_visible()
    expect(message).to_contain_text("greater than or equal to 0")
    expect(front).to_have_attribute("aria-invalid", "true")
    expect(page.locator("#p-mass_kg-error")).to_be_hidden()
    expect(page.get_by_test_id("eri-state")).to_contain_text("Fix the marked fields")
    shoot(page, "profile_error")
    # a rule between fields: the inner radius must stay below the outer one
    front.fill("152.3")
    expect(message).to_be_hidden()
    page.get_by_label("Inner radius r2 (m)").fill("0.4")
    inner = page.locator("#p-roadwheels-inner_radius_m-error")
    expect(inner).to_contain_text("must be smaller than outer_radius_m")
    page.get_by_label("Inner radius r2 (m)").fill("0.22")
    expect(inner).to_be_hidden()
    expect(total).to_contain_text("Total 2,368.3 kg·m²")
    page.get_by_role("button", name="Create profile").click()
    expect(page.get_by_role("heading", name=re.compile(r"^e2e-25t \(version 1"))).to_be_visible()
    row = page.locator("[data-profile='e2e-25t']")
    expect(row).to_contain_text("2,368.3 kg·m²")
    shoot(page, "profiles")
    saved = console.api()("GET", "/api/profiles/e2e-25t").json()
    assert saved["data"]["mass_kg"] == 25000
    assert abs(saved["eri"]["total"] - 2368.27) < 0.05
    # editing makes version 2
    page.get_by_label("Mass (kg)").fill("26000")
    page.get_by_role("button", name="Save as version 2").click()
    expect(page.get_by_role("heading", name=re.compile(r"^e2e-25t \(version 2"))).to_be_visible()


def test_a_profile_with_coastdown_coefficients(console: Console) -> None:
    """The road load as coastdown coefficients (A, B, C): a refused value at its field,
    saved as the profile's ``road_load``, shown again when reopened; all empty: no section.
    With the coefficients the physical road-load fields may be left empty, without them the
    first empty one is marked."""
    page, guard = console.page("operator")
    guard.allowed_statuses.add(422)
    page.goto("/profiles")
    page.get_by_role("button", name="New profile").click()
    page.get_by_label("Name").fill("e2e-coastdown")
    road = page.get_by_test_id("road-load-fields")
    road.get_by_label(re.compile("Coastdown A")).fill("-1")
    message = page.locator("#p-road_load-a_n-error")
    expect(message).to_contain_text("greater than or equal to 0")
    road.get_by_label(re.compile("Coastdown A")).fill("")
    # neither the physical road load nor coefficients: the first missing field says so
    for label in ("Frontal area", "Drag coefficient", "Air density", "Rolling resistance"):
        page.get_by_label(re.compile(f"^{label}")).fill("")
    physical = page.locator("#p-frontal_area_m2-error")
    expect(physical).to_contain_text("required unless road_load gives the coastdown")
    road.get_by_label(re.compile("Coastdown A")).fill("9810")
    road.get_by_label(re.compile("Coastdown B")).fill("120")
    road.get_by_label(re.compile("Coastdown C")).fill("2.95")
    expect(message).to_be_hidden()
    expect(physical).to_be_hidden()
    page.get_by_role("button", name="Create profile").click()
    expect(
        page.get_by_role("heading", name=re.compile(r"^e2e-coastdown \(version 1"))
    ).to_be_visible()
    api = console.api()
    saved = api("GET", "/api/profiles/e2e-coastdown").json()["data"]
    assert saved["road_load"] == {"a_n": 9810, "b_n_s_m": 120, "c_n_s2_m2": 2.95}
    # the coefficients alone: the physical road-load fields stay empty
    assert saved["frontal_area_m2"] is None and saved["rolling_resistance"] is None
    page.reload()
    expect(road.get_by_label(re.compile("Coastdown B"))).to_have_value("120")
    # a copy without coefficients has no road_load section
    page.get_by_role("button", name="New profile").click()
    page.get_by_label("Name").fill("e2e-physical")
    page.get_by_role("button", name="Create profile").click()
    expect(
        page.get_by_role("heading", name=re.compile(r"^e2e-physical \(version 1"))
    ).to_be_visible()
    assert api("GET", "/api/profiles/e2e-physical").json()["data"].get("road_load") is None
