"""Run CSV (the ``ddtv simulate --out`` format) and campaign CSV."""

from __future__ import annotations

import csv
import dataclasses
import io

import numpy as np
import pytest

from controller.data.rundata import RUN_COLUMNS, SIM_COLUMNS, analysis_rows
from server.reports.csv import CAMPAIGN_COLUMNS, campaign_csv, run_csv
from server.reports.record import CampaignRecord, FloatArray, RunRecord
from tests.server.reports.builders import chunk_source


def parse(blocks: list[bytes]) -> tuple[list[str], FloatArray]:
    text = b"".join(blocks).decode("ascii")
    lines = text.splitlines()
    values = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return lines[0].split(","), values


def test_header_and_values_to_nine_digits(combined_run: tuple[RunRecord, FloatArray]) -> None:
    record, data = combined_run
    blocks = list(run_csv(record))
    header, values = parse(blocks)
    assert header == list(SIM_COLUMNS)
    expected = analysis_rows(data)
    assert values.shape == expected.shape
    np.testing.assert_allclose(values, expected, rtol=5e-9, atol=0, equal_nan=True)
    assert not np.allclose(values, expected, rtol=1e-12, atol=0, equal_nan=True)  # %.9g, not repr


def test_streams_one_block_per_chunk(combined_run: tuple[RunRecord, FloatArray]) -> None:
    record, data = combined_run
    blocks = list(run_csv(record))
    assert len(blocks) == 1 + -(-data.shape[0] // 500)  # header, then one per 500-row chunk
    assert blocks[0] == (",".join(SIM_COLUMNS) + "\n").encode()
    assert all(b.endswith(b"\n") for b in blocks)


def test_nan_written_as_nan(combined_run: tuple[RunRecord, FloatArray]) -> None:
    record, data = combined_run
    nan_rows = np.flatnonzero(np.isnan(data[:, RUN_COLUMNS.index("mu_pct")]))
    assert nan_rows.size  # the run starts below the exclusion threshold somewhere
    lines = b"".join(run_csv(record)).decode().splitlines()
    for i in nan_rows[:5]:
        assert lines[1 + i].split(",")[RUN_COLUMNS.index("mu_pct")] == "nan"


def test_columns_picked_by_name_not_position(combined_run: tuple[RunRecord, FloatArray]) -> None:
    record, data = combined_run
    order = list(reversed(range(data.shape[1])))
    shuffled = dataclasses.replace(
        record,
        columns=tuple(record.columns[i] for i in order),
        chunks=chunk_source(data[:, order], 700),
    )
    assert b"".join(run_csv(shuffled)) == b"".join(run_csv(record))


def test_run_without_samples_is_the_header(failed_run: RunRecord) -> None:
    assert list(run_csv(failed_run)) == [(",".join(SIM_COLUMNS) + "\n").encode()]


def campaign_rows(campaign: CampaignRecord) -> list[dict[str, str]]:
    text = b"".join(campaign_csv(campaign)).decode()
    return list(csv.DictReader(io.StringIO(text)))


def test_campaign_csv(
    combined_run: tuple[RunRecord, FloatArray],
    ideal_run: tuple[RunRecord, FloatArray],
    failed_run: RunRecord,
) -> None:
    runs = [combined_run[0], ideal_run[0], failed_run]
    text = b"".join(campaign_csv(CampaignRecord({"schedule_name": "s"}, runs))).decode()
    assert text.splitlines()[0] == ",".join(CAMPAIGN_COLUMNS)
    rows = campaign_rows(CampaignRecord({"schedule_name": "s"}, runs))
    assert [r["run_id"] for r in rows] == [r.meta["run_id"] for r in runs]
    combined = rows[0]
    s = combined_run[0].summary
    assert float(combined["mu_filtered_within_2pct"]) == pytest.approx(
        s["mu"]["filtered"]["within_2pct"], rel=1e-8
    )
    assert float(combined["tracking_rms_r_kmh"]) == pytest.approx(
        s["tracking"]["right"]["rms_kmh"], rel=1e-8
    )
    assert float(combined["drive_l_kwh"]) == pytest.approx(s["energy_kwh"]["drive_l_kwh"], rel=1e-8)
    assert combined["passed"] == "false" and rows[1]["passed"] == "true"
    assert combined["cycle_sha256"] == "ab" * 32 and combined["profile"] == "30t"
    failed = rows[2]
    assert failed["state"] == "failed" and failed["reason"] == "worker_lost"
    for key in ("duration_s", "mu_raw_within_2pct", "mu_filtered_rms_pct", "regen_r_kwh"):
        assert failed[key] == ""
    assert failed["passed"] == "false"


def test_campaign_csv_quotes_a_reason_with_a_comma(failed_run: RunRecord) -> None:
    meta = {**failed_run.meta, "reason": 'limit, "estop"'}
    run = dataclasses.replace(failed_run, meta=meta, criteria=[])
    (row,) = campaign_rows(CampaignRecord({}, [run]))
    assert row["reason"] == 'limit, "estop"'
    assert row["passed"] == ""


def test_a_run_recorded_before_the_steering_columns_has_them_empty(
    combined_run: tuple[RunRecord, FloatArray],
) -> None:
    record, data = combined_run
    new = ("curvature_1_m", "omega_ref_l_rad_s", "omega_ref_r_rad_s")
    keep = [i for i, name in enumerate(record.columns) if name not in new]
    old = dataclasses.replace(
        record,
        columns=tuple(record.columns[i] for i in keep),
        chunks=chunk_source(data[:, keep], 500),
    )
    header, values = parse(list(run_csv(old)))
    assert header == list(SIM_COLUMNS)
    for name in new:
        assert np.isnan(values[:, RUN_COLUMNS.index(name)]).all()
    mu = RUN_COLUMNS.index("mu_pct")
    np.testing.assert_allclose(values[:, mu], data[:, mu], rtol=5e-9, equal_nan=True)
