"""The campaign CSV neutralises text a spreadsheet would run as a formula (OWASP CSV
injection): a leading ``'``; numbers stay numbers."""

from __future__ import annotations

import csv
import dataclasses
import io
from typing import Any

import pytest

from server.reports.csv import campaign_csv, spreadsheet_safe
from server.reports.record import CampaignRecord, RunRecord
from tests.server.conftest import Api
from tests.server.resources import register_bench

HYPERLINK = '=HYPERLINK("http://evil.example/?leak="&A1,"details")'


def rows_of(data: bytes) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(data.decode())))


@pytest.mark.parametrize(
    ("text", "written"),
    [
        (HYPERLINK, "'" + HYPERLINK),
        ("+1+cmd|' /C calc'!A0", "'+1+cmd|' /C calc'!A0"),
        ("-2+3", "'-2+3"),
        ("@SUM(A1:A9)", "'@SUM(A1:A9)"),
        ("\tindent", "'\tindent"),
        ("\r=1", "'\r=1"),
        ("-1.5", "-1.5"),  # a plain number is no formula
        ("+2e3", "+2e3"),
        ("Group 1: 20 t = straight", "Group 1: 20 t = straight"),
        ("", ""),
    ],
)
def test_spreadsheet_safe(text: str, written: str) -> None:
    assert spreadsheet_safe(text) == written


def test_text_cells_neutralised_numbers_kept(failed_run: RunRecord) -> None:
    meta = {
        **failed_run.meta,
        "schedule_name": HYPERLINK,
        "group_name": "@SUM(1+1)",
        "bench_name": "-rig",
        "reason": "+fault",
        "repetition": -1,
    }
    summary: dict[str, Any] = {"duration_s": -1.5, "energy_kwh": {"regen_l_kwh": -0.25}}
    run = dataclasses.replace(failed_run, meta=meta, summary=summary, criteria=[])
    (row,) = rows_of(b"".join(campaign_csv(CampaignRecord({}, [run]))))
    assert row["schedule_name"] == "'" + HYPERLINK
    assert row["group_name"] == "'@SUM(1+1)"
    assert row["bench_name"] == "'-rig"
    assert row["reason"] == "'+fault"
    assert row["repetition"] == "-1"
    assert row["duration_s"] == "-1.5"
    assert row["regen_l_kwh"] == "-0.25"


def test_a_campaign_named_as_a_formula_downloads_neutralised(sqlite_api: Api) -> None:
    register_bench(sqlite_api)
    body = {
        "name": HYPERLINK,
        "groups": [{"name": "=1+1", "profile": "20t", "cycle": "straight"}],
    }
    r = sqlite_api.post("/api/schedules", json=body)
    assert r.status_code == 201, r.text
    schedule_id = r.json()["id"]
    r = sqlite_api.post(f"/api/schedules/{schedule_id}/start", json={"pace": "fast"})
    assert r.status_code == 201, r.text
    download = sqlite_api.get(f"/api/schedules/{schedule_id}/report.csv")
    assert download.status_code == 200, download.text
    (row,) = rows_of(download.content)
    assert row["schedule_name"] == "'" + HYPERLINK
    assert row["group_name"] == "'=1+1"
    assert row["state"] == "queued" and row["profile"] == "20t"
