"""Skid steering in the console: the profile's steering fields with the server's
messages and the 2 x 2 steering inertia, the x-y path of a cycle that turns, and a turning
run's per-side load and mu (run page, report, compare)."""

from __future__ import annotations

import math
import re
from typing import Any

from playwright.sync_api import Page, expect

from server.db.base import transaction
from server.db.models import Run
from tests.e2e.conftest import FIG11, Console, shoot, trace_points
from tests.server.conftest import wait_run

SIDES = "#plot-sides"
SIDE_TRACES = (
    "load reference left",
    "actual load left",
    "load reference right",
    "actual load right",
    "μ left",
    "μ right",
)
# the per-side columns of the run data (controller/data/rundata.py), and curvature
SIDE_COLUMNS = (
    "curvature_1_m",
    "T_ref_l_Nm",
    "T_ref_r_Nm",
    "T_act_l_Nm",
    "T_act_r_Nm",
    "mu_l_pct",
    "mu_r_pct",
)


def kgm2(value: float) -> str:
    """The console's number format for an inertia (en-US, one decimal)."""
    return f"{value:,.1f}"


def matrix(page: Page) -> list[list[str]]:
    cells: list[list[str]] = page.evaluate(
        """() => [...document.querySelectorAll("[data-testid=steering-matrix] tbody tr")]
            .map((tr) => [...tr.querySelectorAll("td")].map((td) => td.textContent))"""
    )
    return cells


def test_profile_steering_fields_errors_and_inertia(console: Console) -> None:
    page, guard = console.page("operator")
    guard.allowed_statuses.add(422)  # the refused tread, on purpose
    call = console.api()
    page.goto("/profiles")
    page.get_by_role("button", name="New profile").click()
    steering = page.get_by_role("group", name="Steering (optional)")
    expect(steering).to_be_visible()
    for label in (
        "Contact length L (m)",
        "Tread B (m)",
        "Lateral μ_max",
        "Yaw inertia I_z (kg·m²)",
    ):
        expect(steering.get_by_label(label)).to_be_visible()
    page.get_by_label("Name").fill("e2e-steer")
    # a copy of 20t, whose steering section leaves I_z to its default
    base: dict[str, Any] = call("GET", "/api/profiles/20t").json()["data"]
    assert base["steering"]["yaw_inertia_kg_m2"] is None
    expect(steering.get_by_label("Tread B (m)")).to_have_value("2.55")
    expect(steering.get_by_label("Yaw inertia I_z (kg·m²)")).to_have_value("")
    want = call("POST", "/api/eri", json={**base, "name": "x"}).json()
    expect(page.get_by_test_id("steering-matrix")).to_be_visible()
    own, cross = kgm2(want["steering_own"]), kgm2(want["steering_cross"])
    assert matrix(page) == [[own, cross], [cross, own]]
    expect(page.get_by_test_id("yaw-inertia")).to_contain_text(
        f"Yaw inertia I_z {want['yaw_inertia']:,.0f} kg·m² (the default"
    )

    # a bad tread: the server's message next to that field, and only there
    tread = steering.get_by_label("Tread B (m)")
    tread.fill("-1")
    message = page.locator("#p-steering-tread_m-error")
    expect(message).to_be_visible()
    expect(message).to_contain_text("greater than 0")
    expect(tread).to_have_attribute("aria-invalid", "true")
    expect(page.locator("#p-steering-track_contact_length_m-error")).to_be_hidden()
    expect(page.locator("#p-mass_kg-error")).to_be_hidden()
    expect(page.get_by_test_id("eri-state")).to_contain_text("Fix the marked fields")
    # and a lateral resistance above its bound
    mu_max = steering.get_by_label("Lateral μ_max")
    mu_max.fill("2")
    expect(page.locator("#p-steering-lateral_resistance_max-error")).to_contain_text(
        "less than or equal to 1.5"
    )
    steering.scroll_into_view_if_needed()
    shoot(page, "profile_steering_error")
    mu_max.fill("0.7")

    # a wider tread and an explicit I_z: the matrix follows the server's breakdown
    tread.fill("3.1")
    steering.get_by_label("Yaw inertia I_z (kg·m²)").fill("150000")
    expect(message).to_be_hidden()
    body = {**base, "name": "x", "steering": {**base["steering"], "tread_m": 3.1}}
    body["steering"]["yaw_inertia_kg_m2"] = 150000
    want2 = call("POST", "/api/eri", json=body).json()
    assert kgm2(want2["steering_own"]) != own
    expect(page.get_by_test_id("steering-matrix").locator("td").first).to_have_text(
        kgm2(want2["steering_own"])
    )
    assert matrix(page)[0] == [kgm2(want2["steering_own"]), kgm2(want2["steering_cross"])]
    expect(page.get_by_test_id("yaw-inertia")).to_have_text("Yaw inertia I_z 150,000 kg·m²")
    high_speed = steering.get_by_label(re.compile("High-speed correction"))
    expect(high_speed).not_to_be_checked()
    high_speed.check()
    page.get_by_role("button", name="Create profile").click()
    expect(page.get_by_role("heading", name=re.compile(r"^e2e-steer \(version 1"))).to_be_visible()
    saved = call("GET", "/api/profiles/e2e-steer").json()["data"]
    assert saved["steering"] == {
        **base["steering"],
        "tread_m": 3.1,
        "yaw_inertia_kg_m2": 150000,
        "high_speed_correction": True,
    }
    # reopened: the steering inertia and the option are shown for the saved version too
    page.reload()
    expect(page.get_by_role("heading", name=re.compile(r"^e2e-steer \(version 1"))).to_be_visible()
    expect(steering.get_by_label(re.compile("High-speed correction"))).to_be_checked()
    expect(page.get_by_test_id("steering-matrix").locator("td").first).to_have_text(
        kgm2(want2["steering_own"])
    )

    # all steering fields empty: the profile is saved without the section
    page.get_by_role("button", name="New profile").click()
    page.get_by_label("Name").fill("e2e-straight")
    for label in ("Contact length L (m)", "Tread B (m)", "Lateral μ_max"):
        steering.get_by_label(label).fill("")
    expect(page.get_by_test_id("steering-none")).to_be_visible()
    expect(page.get_by_test_id("steering-matrix")).to_have_count(0)
    page.get_by_role("button", name="Create profile").click()
    expect(
        page.get_by_role("heading", name=re.compile(r"^e2e-straight \(version 1"))
    ).to_be_visible()
    straight = call("GET", "/api/profiles/e2e-straight").json()["data"]
    assert straight.get("steering") is None
    # half a section is refused at the field left empty
    page.get_by_role("button", name="New profile").click()
    page.get_by_label("Name").fill("e2e-half")
    steering.get_by_label("Contact length L (m)").fill("")
    expect(page.locator("#p-steering-track_contact_length_m-error")).to_be_visible()
    expect(page.locator("#p-steering-tread_m-error")).to_be_hidden()


def integrate_path(t: list[float], v_kmh: list[float], kappa: list[float]) -> tuple[float, float]:
    """End point of psi' = v kappa, x' = v cos psi, y' = v sin psi (a reference written
    apart from the console's: forward Euler on a 10x finer linear interpolation)."""
    x = y = psi = 0.0
    for i in range(1, len(t)):
        for j in range(10):
            a = (j + 0.5) / 10
            v = ((1 - a) * v_kmh[i - 1] + a * v_kmh[i]) / 3.6
            k = (1 - a) * kappa[i - 1] + a * kappa[i]
            dt = (t[i] - t[i - 1]) / 10
            psi_mid = psi + 0.5 * v * k * dt
            x += v * math.cos(psi_mid) * dt
            y += v * math.sin(psi_mid) * dt
            psi += v * k * dt
    return x, y


def test_the_preview_of_turns_draws_its_path(console: Console) -> None:
    page, _ = console.page("viewer")
    cycles = console.api("viewer")("GET", "/api/cycles").json()
    turns = next(c for c in cycles if c["name"] == "turns")
    straight = next(c for c in cycles if c["name"] == "straight")
    page.goto(f"/cycles?id={straight['id']}")
    expect(page.get_by_role("heading", name="Preview: straight")).to_be_visible()
    expect(page.get_by_test_id("cycle-path")).to_be_hidden()  # no curvature: no path
    page.locator("tr[data-cycle='turns']").get_by_role("button", name="Preview").click()
    expect(page.get_by_role("heading", name="Preview: turns")).to_be_visible()
    path = page.get_by_test_id("cycle-path")
    expect(path).to_be_visible()
    expect(path).to_have_attribute("data-drawn", "true")
    fig = page.evaluate(
        """() => { const el = document.querySelector("[data-testid=cycle-path]");
            return { x: el.data[0].x, y: el.data[0].y,
                     scaleanchor: el.layout.yaxis.scaleanchor, ratio: el.layout.yaxis.scaleratio,
                     xt: el.layout.xaxis.title.text, yt: el.layout.yaxis.title.text }; }"""
    )
    assert (fig["scaleanchor"], fig["ratio"], fig["xt"], fig["yt"]) == ("x", 1, "x (m)", "y (m)")
    doc = console.api("viewer")("GET", f"/api/cycles/{turns['id']}/preview?points=1000").json()
    assert len(fig["x"]) == len(doc["t_s"]) > 500
    # the path is the integral of the preview: the same end point as an independent one
    end = integrate_path(doc["t_s"], doc["v_target_kmh"], doc["curvature_1_m"])
    assert math.dist((fig["x"][-1], fig["y"][-1]), end) < 0.01 * turns["duration_s"] * 15 / 3.6
    # it turns: the path leaves the start line (y spans tens of metres at 15-30 m radius)
    assert max(fig["y"]) - min(fig["y"]) > 20
    # the cycle's distance: 15 km/h over its length, give or take the ramps
    length = sum(
        math.dist((fig["x"][i - 1], fig["y"][i - 1]), (fig["x"][i], fig["y"][i]))
        for i in range(1, len(fig["x"]))
    )
    v_mean = sum(doc["v_target_kmh"]) / len(doc["v_target_kmh"]) / 3.6
    assert abs(length - v_mean * turns["duration_s"]) < 0.03 * length
    expect(page.get_by_test_id("cycle-path-note")).to_contain_text("tightest radius")
    shoot(page, "cycle_path")


def side_numbers(page: Page) -> dict[str, list[str]]:
    rows: dict[str, list[str]] = page.evaluate(
        """() => Object.fromEntries([...document.querySelectorAll(
                "[data-testid=mu-side-table] tbody tr")].map((tr) => {
                const td = [...tr.querySelectorAll("td")].map((c) => c.textContent);
                return [td[0], td.slice(1)]; }))"""
    )
    return rows


def test_a_turning_runs_report_shows_load_and_mu_per_side(console: Console) -> None:
    call = console.api()
    ids = []
    for cycle in ("turns", "straight"):
        r = call("POST", "/api/runs", json={"profile": "30t", "cycle": cycle, "pace": "fast"})
        assert r.status_code == 201, r.text
        ids.append(r.json()["id"])
    turning, straight = (
        wait_run(console.server, i, ("completed", "aborted", "failed")) for i in ids
    )
    assert turning["state"] == straight["state"] == "completed"
    page, _ = console.page("viewer")
    page.goto(f"/runs/{turning['id']}")
    expect(page.get_by_role("heading", name=re.compile(r"^Report: completed"))).to_be_visible()
    # the whole-vehicle figure is as it was, the per-side one under it
    expect(page.locator(SIDES)).to_be_visible()
    page.wait_for_function(
        """() => { const d = document.querySelector("#plot-sides");
            return d && d.data && d.data.length === 7; }"""
    )
    for name in FIG11:
        assert trace_points(page, name) > 100, name
    counts = {name: trace_points(page, name, SIDES) for name in SIDE_TRACES}
    assert all(n > 100 for n in counts.values()), counts
    expect(page.get_by_test_id("sides-not-recorded")).to_be_hidden()
    # in a turn the sides carry different loads: the two actual torques differ somewhere
    spread = page.evaluate(
        """() => { const d = document.querySelector("#plot-sides").data;
            const l = d.find((t) => t.name === "actual load left").y;
            const r = d.find((t) => t.name === "actual load right").y;
            let m = 0; l.forEach((v, i) => { if (v !== null && r[i] !== null)
                m = Math.max(m, Math.abs(v - r[i])); }); return m; }"""
    )
    assert spread > 100  # N m
    # the per-side mu table: the summary's numbers, left and right
    summary = call("GET", f"/api/runs/{turning['id']}").json()["summary"]
    per_side = summary["mu"]["per_side"]
    rows = side_numbers(page)
    assert set(rows) == {"left", "right"}
    for side in ("left", "right"):
        f = per_side[side]["filtered"]
        assert rows[side][0] == f"{100 * f['within_2pct']:.2f} %"
        assert rows[side][2] == f"{f['rms_pct']:.3f} %"
        assert rows[side][4] == f"{100 * per_side[side]['raw']['within_2pct']:.2f} %"
    st = summary["steering"]
    assert st["turning_samples"] > 0
    card = page.get_by_test_id("steering-summary")
    expect(card).to_contain_text(f"{st['turning_samples']:,}")
    expect(card).to_contain_text(f"{st['mean_target_radius_m']:.1f} m")
    expect(card).to_contain_text(f"{st['peak_outer_torque_nm']:,.1f} N·m")
    expect(page.get_by_test_id("window-side-table")).to_be_visible()
    page.get_by_test_id("plot-sides").scroll_into_view_if_needed()
    shoot(page, "run_sides")

    # the straight run: no steering summary; its sides are recorded too (half each)
    page.goto(f"/runs/{straight['id']}")
    expect(page.get_by_role("heading", name=re.compile(r"^Report: completed"))).to_be_visible()
    expect(page.get_by_test_id("mu-side-table")).to_be_visible()
    expect(page.get_by_test_id("steering-summary")).to_have_count(0)

    # compare, per side: each run's reference and actual torque on each side, and mu
    page.goto(f"/compare?runs={turning['id']},{straight['id']}")
    expect(page.get_by_test_id("compare-speed")).to_be_visible()
    expect(page.get_by_test_id("compare-torque-left")).to_be_hidden()
    page.get_by_label("View").select_option("Per side")
    expect(page).to_have_url(re.compile(r"view=sides"))
    for testid in (
        "compare-torque-left",
        "compare-torque-right",
        "compare-mu-left",
        "compare-mu-right",
    ):
        expect(page.get_by_test_id(testid)).to_be_visible()
    expect(page.get_by_test_id("compare-speed")).to_be_hidden()
    page.wait_for_function(
        """() => ["left", "right"].every((s) => {
            const el = document.querySelector(`[data-testid=compare-mu-${s}]`);
            return el && el.data && el.data.length === 2; })"""
    )
    names = page.evaluate(
        """() => document.querySelector("[data-testid=compare-torque-left]")
            .data.map((t) => t.name)"""
    )
    tags = [f"run {turning['id']}", f"run {straight['id']}"]
    assert names == [
        f"{tags[0]} reference",
        f"{tags[0]} actual",
        f"{tags[1]} reference",
        f"{tags[1]} actual",
    ]
    mu_points = page.evaluate(
        """() => document.querySelector("[data-testid=compare-mu-right]")
            .data.map((t) => t.x.length)"""
    )
    assert len(mu_points) == 2 and min(mu_points) > 100
    table = page.get_by_test_id("compare-table")
    left_2 = f"{100 * per_side['left']['filtered']['within_2pct']:.2f} %"
    expect(table.locator("tr", has_text="μ left / right filtered within ±2 %")).to_contain_text(
        left_2
    )
    shoot(page, "compare_sides")
    # back to the whole vehicle: the overlay is drawn again
    page.get_by_label("View").select_option("Whole vehicle")
    expect(page.get_by_test_id("compare-speed")).to_be_visible()
    expect(page.get_by_test_id("compare-torque-left")).to_be_hidden()


def test_a_run_from_before_per_side_data_still_renders(console: Console) -> None:
    """A run stored before skid steering: its columns stop at mu_pct and its summary has no
    per-side mu nor steering (made here by taking them out of a fresh run's row)."""
    console.upload_cycle("e2e-old-3s", 3.0)
    r = console.api()(
        "POST", "/api/runs", json={"profile": "20t", "cycle": "e2e-old-3s", "pace": "fast"}
    )
    assert r.status_code == 201, r.text
    run = wait_run(console.server, r.json()["id"], ("completed", "aborted", "failed"))
    assert run["state"] == "completed"
    newer = set(SIDE_COLUMNS) | {"omega_ref_l_rad_s", "omega_ref_r_rad_s"}
    with transaction(console.server.ctx.sessions) as db:
        row = db.get(Run, run["id"])
        assert row is not None and row.columns and row.summary
        row.columns = [c for c in row.columns if c not in newer]
        summary = {
            k: v for k, v in row.summary.items() if k not in ("steering", "windows_per_side")
        }
        summary["mu"] = {k: v for k, v in summary["mu"].items() if k != "per_side"}
        row.summary = summary
    page, guard = console.page("viewer")
    guard.allowed_statuses.add(422)  # the first series question names the new columns
    page.goto(f"/runs/{run['id']}")
    expect(page.get_by_role("heading", name=re.compile(r"^Report: completed"))).to_be_visible()
    page.wait_for_function(
        """() => { const d = document.querySelector("#plot-run");
            return d && d.data && d.data.length === 7; }"""
    )
    for name in FIG11:
        assert trace_points(page, name) > 100, name
    expect(page.get_by_test_id("sides-not-recorded")).to_be_visible()
    expect(page.locator(SIDES)).to_be_hidden()
    expect(page.get_by_test_id("mu-sides-not-recorded")).to_contain_text("Not recorded")
    expect(page.get_by_test_id("mu-side-table")).to_have_count(0)
    expect(page.get_by_test_id("steering-summary")).to_have_count(0)
    expect(page.get_by_test_id("mu-table")).to_be_visible()
    # compare it, per side, with a run that has them: it is named and left out
    other = console.api()(
        "POST", "/api/runs", json={"profile": "20t", "cycle": "e2e-old-3s", "pace": "fast"}
    )
    fresh = wait_run(console.server, other.json()["id"], ("completed", "aborted", "failed"))
    page.goto(f"/compare?runs={run['id']},{fresh['id']}&view=sides")
    note = page.get_by_test_id("compare-sides-note")
    expect(note).to_have_text(
        f"Per side not recorded for run {run['id']} (runs from before per-side data): left out."
    )
    page.wait_for_function(
        """() => { const el = document.querySelector("[data-testid=compare-torque-left]");
            return el && el.data && el.data.length === 2; }"""
    )
    table = page.get_by_test_id("compare-table")
    expect(table.locator("tr", has_text="μ left / right filtered RMS")).to_contain_text(
        "not recorded"
    )
