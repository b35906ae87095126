"""Off-road in the console: a GPS route uploaded on the Cycles page and its course's
elevation and grade against distance, the built-in course's terrain sections, a Terrain
choice where a run is started (shown on the run) and in the schedule editor, and the
profile editor keeping the tracks section."""

from __future__ import annotations

import re
from typing import Any

from playwright.sync_api import FilePayload, expect

from tests.e2e.conftest import Console, shoot, trace_points
from tests.server.conftest import wait_for
from tests.server.test_response_models import gpx_route

COURSE_PLOT = "[data-testid=cycle-preview]"


def test_a_gpx_route_becomes_a_course_plotted_against_distance(console: Console) -> None:
    page, guard = console.page("operator")
    guard.allowed_statuses.add(422)  # the refused smoothing window, on purpose
    page.goto("/cycles")
    form = page.locator("#gpx-upload")
    expect(form.get_by_role("heading", name="Upload a GPS route (GPX)")).to_be_visible()
    route: FilePayload = {
        "name": "route.gpx",
        "mimeType": "application/gpx+xml",
        "buffer": gpx_route(300),
    }
    form.get_by_label("GPX file").set_input_files(route)
    expect(form.get_by_label("Name")).to_have_value("route")
    form.get_by_label("Name").fill("e2e-route")
    form.get_by_label("Smoothing window").fill("1")  # under the 2 m the grid allows
    form.get_by_role("button", name="Upload route").click()
    expect(form.locator("[data-path='smooth_m'] ~ .field-error")).to_contain_text(
        "greater than or equal to 2"
    )
    form.get_by_label("Smoothing window").fill("50")
    form.get_by_label("Constant speed").fill("12")
    form.get_by_label("Terrain").select_option("snow")
    form.get_by_role("button", name="Upload route").click()
    expect(page.locator("[data-cycle='e2e-route']")).to_be_visible()
    expect(page.locator("[data-cycle='e2e-route']")).to_contain_text("course")
    expect(page.get_by_role("heading", name="Preview: e2e-route")).to_be_visible()
    expect(page.locator(COURSE_PLOT)).to_have_attribute("data-kind", "course")
    assert trace_points(page, "elevation", COURSE_PLOT) > 100
    assert trace_points(page, "grade", COURSE_PLOT) > 100
    x_title = page.evaluate(
        f"() => document.querySelector('{COURSE_PLOT}').layout.xaxis.title.text"
    )
    assert x_title == "distance s (m)"
    expect(page.get_by_text(re.compile(r"Course of 1,6\d\d m"))).to_be_visible()
    course = console.api()("GET", "/api/cycles/e2e-route/course").json()
    assert [s["terrain"] for s in course["sections"]] == ["snow"]
    assert set(course["v_target_kmh"]) == {12.0}
    shoot(page, "course_gpx")
    # the built-in course: its four terrain sections shaded under the elevation
    page.locator("[data-cycle='sand-hill']").get_by_role("button", name="Preview").click()
    expect(page.get_by_role("heading", name="Preview: sand-hill")).to_be_visible()
    expect(page.locator(COURSE_PLOT)).to_have_attribute("data-sections", "4")
    labels = page.evaluate(
        f"() => document.querySelector('{COURSE_PLOT}').layout.annotations.map((a) => a.text)"
    )
    assert labels == ["hard", "dry-sand", "snow", "hard"]
    shoot(page, "course_sand_hill")


def test_a_run_on_a_chosen_terrain_shows_it(console: Console) -> None:
    page, _ = console.page("operator")
    page.goto("/runs")
    form = page.locator("#new-run")
    form.get_by_label("Profile").select_option("20t")
    form.get_by_label("Cycle").select_option("straight")
    form.get_by_label("Bench", exact=True).select_option("sim-1")
    terrain = form.get_by_label("Terrain")
    expect(terrain).to_have_value("hard")
    options = terrain.locator("option").all_inner_texts()
    assert options[:2] == ["hard (no soil)", "dry-sand"] and "snow" in options
    terrain.select_option("dry-sand")
    form.locator("#pace-fast").check()
    form.get_by_role("button", name="Start run").click()
    expect(page).to_have_url(re.compile(r"/runs/\d+$"))
    run_id = int(page.url.rsplit("/", 1)[1])
    expect(page.locator("dl.meta")).to_contain_text("Terrain")
    expect(page.locator("dl.meta")).to_contain_text("dry-sand")
    expect(page.get_by_test_id("run-state")).to_have_text(
        re.compile("completed|aborted|failed"), timeout=60_000
    )

    # at pace fast the run's data may still be arriving when it shows completed
    def stored() -> dict[str, Any] | None:
        doc: dict[str, Any] = console.api()("GET", f"/api/runs/{run_id}").json()
        return doc if doc["stored_rows"] >= doc["samples"] else None

    run = wait_for(stored, "the run's data stored", timeout=60)
    assert run["terrain"] == "dry-sand" and run["reproduction"]["terrain"] == "dry-sand"
    page.reload()
    expect(page.locator("dl.meta")).to_contain_text("dry-sand")
    # the hull speed and slip traces: drawn exactly when the run recorded them
    recorded = console.api()(
        "GET", f"/api/runs/{run_id}/series", params={"columns": "t_s,slip_l", "points": 10}
    )
    vehicle = page.get_by_test_id("plot-vehicle")
    if recorded.status_code == 200 and run["stored_rows"]:
        # drawn after the run's stored figures (a busy machine: give it time)
        expect(vehicle).to_have_attribute("data-drawn", "true", timeout=60_000)
        assert trace_points(page, "slip left", "#plot-vehicle") > 10
        assert trace_points(page, "hull speed", "#plot-vehicle") > 10
    else:
        expect(vehicle).to_be_hidden()
    # the report's terrain card, where the summary has the terrain statistics
    card = page.get_by_test_id("terrain-summary")
    if "traction_limited_s" in (run["summary"] or {}):
        expect(card).to_contain_text("Traction limited")
        expect(card).to_contain_text("dry-sand")
    else:
        expect(card).to_have_count(0)


def test_a_schedule_group_takes_a_terrain(console: Console) -> None:
    page, _ = console.page("operator")
    page.goto("/schedules")
    page.get_by_role("button", name="New schedule").click()
    expect(page.get_by_role("heading", name="New schedule")).to_be_visible()
    page.get_by_label("Name", exact=True).fill("e2e on snow")
    page.get_by_label("Group name").fill("snow, 20 t")
    page.get_by_label("Profile").select_option("20t")
    page.get_by_label("Cycle").select_option("straight")
    page.get_by_label("Terrain").select_option("snow")
    page.get_by_role("button", name="Create schedule").click()
    expect(page.get_by_role("heading", name="Schedule: e2e on snow")).to_be_visible()
    expect(page.get_by_label("Terrain")).to_have_value("snow")
    saved = console.api()("GET", "/api/schedules/e2e on snow").json()
    assert [g["terrain"] for g in saved["groups"]] == ["snow"]


def test_the_profile_editor_keeps_the_tracks_section(console: Console) -> None:
    api = console.api()
    doc = api("GET", "/api/profiles/20t").json()["data"]
    created = api("POST", "/api/profiles", json={**doc, "name": "e2e-tracked"}).json()
    assert created["data"]["tracks"] == {"width_m": 0.45, "contact_length_m": 3.6}
    page, _ = console.page("operator")
    page.goto(f"/profiles?id={created['id']}")
    expect(
        page.get_by_role("heading", name=re.compile(r"^e2e-tracked \(version 1"))
    ).to_be_visible()
    tracks = page.get_by_test_id("tracks-fields")
    expect(tracks.get_by_label(re.compile("Track width"))).to_have_value("0.45")
    page.get_by_label("Mass (kg)").fill("20500")
    page.get_by_role("button", name="Save as version 2").click()
    expect(
        page.get_by_role("heading", name=re.compile(r"^e2e-tracked \(version 2"))
    ).to_be_visible()
    saved = api("GET", "/api/profiles/e2e-tracked").json()["data"]
    assert saved["mass_kg"] == 20500
    assert saved["tracks"] == {"width_m": 0.45, "contact_length_m": 3.6}
    # both emptied: the section is left out
    tracks.get_by_label(re.compile("Track width")).fill("")
    tracks.get_by_label(re.compile("Contact length l")).fill("")
    page.get_by_role("button", name="Save as version 3").click()
    expect(
        page.get_by_role("heading", name=re.compile(r"^e2e-tracked \(version 3"))
    ).to_be_visible()
    assert api("GET", "/api/profiles/e2e-tracked").json()["data"].get("tracks") is None
