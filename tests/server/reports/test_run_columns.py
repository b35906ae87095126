"""Every report reads a run by its own stored columns: a run stored before the vehicle
columns (34) and one with them (41) both export, plot and report correctly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from asammdf import MDF

from controller.data.rundata import (
    FILE_COL,
    RUN_COLUMNS,
    RUN_FILE_COLUMNS,
    SIM_COLUMNS,
    VEHICLE_COLUMNS,
)
from server.reports.columns import export_columns, iter_columns_filled
from server.reports.csv import run_csv
from server.reports.mf4 import write_run_mf4
from server.reports.pdf import write_run_pdf
from server.reports.record import FloatArray, RunRecord
from server.reports.series import collect_series
from tests.server.reports.builders import LEGACY_COLUMNS, chunk_source, legacy_record


@pytest.fixture(scope="module")
def soil_run(combined_run: tuple[RunRecord, FloatArray]) -> tuple[RunRecord, FloatArray]:
    """The combined run with vehicle columns of a soft terrain: slip rising 0 to 0.3, the hull
    at (1 - slip) of the track speed, and a summary with the terrain statistics."""
    record, data = combined_run
    soil = data.copy()
    n = soil.shape[0]
    slip = np.linspace(0.0, 0.3, n)
    track = soil[:, FILE_COL["omega_act_l_rad_s"]] * 0.3 * 3.6
    soil[:, FILE_COL["v_vehicle_kmh"]] = track * (1.0 - slip)
    soil[:, FILE_COL["slip_l"]] = slip
    soil[:, FILE_COL["slip_r"]] = slip / 2
    soil[:, FILE_COL["terrain"]] = 1.0
    summary = {
        **record.summary,
        "terrain": {"dry-sand": {"samples": n, "slip_l": {"mean": 0.15, "peak": 0.3}}},
        "traction_limited_s": 0.25,
    }
    meta = {**record.meta, "terrain": "dry-sand"}
    out = RunRecord(
        meta=meta,
        profile=record.profile,
        bench=record.bench,
        summary=summary,
        columns=RUN_FILE_COLUMNS,
        chunks=chunk_source(soil, 500),
        criteria=record.criteria,
    )
    return out, soil


def test_the_two_layouts() -> None:
    assert len(LEGACY_COLUMNS) == 34 and len(RUN_FILE_COLUMNS) == 41
    assert RUN_FILE_COLUMNS[:34] == LEGACY_COLUMNS
    assert export_columns(LEGACY_COLUMNS) == RUN_COLUMNS
    assert export_columns(RUN_FILE_COLUMNS) == SIM_COLUMNS
    assert export_columns((*RUN_FILE_COLUMNS, "later_x")) == (*SIM_COLUMNS, "later_x")


def test_a_missing_column_reads_nan() -> None:
    data = np.arange(6.0).reshape(3, 2)
    (block,) = iter_columns_filled(chunk_source(data, 10), ("a", "b"), ("b", "c", "a"))
    np.testing.assert_array_equal(block[:, 0], data[:, 1])
    assert np.isnan(block[:, 1]).all()
    np.testing.assert_array_equal(block[:, 2], data[:, 0])


def _csv(record: RunRecord) -> tuple[list[str], FloatArray]:
    lines = b"".join(run_csv(record)).decode().splitlines()
    values = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return lines[0].split(","), values


def test_csv_of_a_34_and_a_41_column_run(
    combined_run: tuple[RunRecord, FloatArray], soil_run: tuple[RunRecord, FloatArray]
) -> None:
    record, data = combined_run
    header, values = _csv(legacy_record(record, data))
    assert header == list(RUN_COLUMNS)
    np.testing.assert_allclose(values, data[:, :28], rtol=5e-9, equal_nan=True)
    soil, rows = soil_run
    header, values = _csv(soil)
    assert header == list(SIM_COLUMNS)
    np.testing.assert_allclose(values[:, :28], rows[:, :28], rtol=5e-9, equal_nan=True)
    vehicle = [FILE_COL[name] for name in VEHICLE_COLUMNS]
    np.testing.assert_allclose(values[:, 28:], rows[:, vehicle], rtol=5e-9, equal_nan=True)


def test_mf4_of_a_34_and_a_41_column_run(
    tmp_path: Path,
    combined_run: tuple[RunRecord, FloatArray],
    soil_run: tuple[RunRecord, FloatArray],
) -> None:
    record, data = combined_run
    for name, rec, rows in (
        ("old", legacy_record(record, data), data[:, :34]),
        ("new", *soil_run),
    ):
        path = tmp_path / f"{name}.mf4"
        write_run_mf4(rec, path)
        with MDF(str(path)) as mdf:
            names = {ch for ch in mdf.channels_db if not ch.startswith("$")}
            assert set(rec.columns) - {"t_s"} <= names
            if name == "new":
                slip = mdf.get("slip_l").samples
                np.testing.assert_array_equal(slip, rows[:, FILE_COL["slip_l"]])
            else:
                assert "slip_l" not in names


def test_series_have_the_vehicle_curves_only_when_recorded(
    combined_run: tuple[RunRecord, FloatArray], soil_run: tuple[RunRecord, FloatArray]
) -> None:
    record, data = combined_run
    old = collect_series(legacy_record(record, data))
    assert old.hull_speed_kmh is None and old.slip_l is None
    assert old.samples == data.shape[0]
    new = collect_series(soil_run[0])
    assert new.hull_speed_kmh is not None and new.slip_l is not None and new.slip_r is not None
    assert float(np.nanmax(new.slip_l[1])) == pytest.approx(0.3)
    np.testing.assert_array_equal(old.speed_left[1], new.speed_left[1])


def test_pdf_of_a_34_and_a_41_column_run(
    tmp_path: Path,
    combined_run: tuple[RunRecord, FloatArray],
    soil_run: tuple[RunRecord, FloatArray],
) -> None:
    from pypdf import PdfReader

    record, data = combined_run
    texts = {}
    for name, rec in (("old", legacy_record(record, data)), ("new", soil_run[0])):
        path = tmp_path / f"{name}.pdf"
        write_run_pdf(rec, path)
        texts[name] = " ".join(page.extract_text() for page in PdfReader(path).pages)
    assert "Terrain and traction" not in texts["old"]
    assert "hard" in texts["old"]  # the run's terrain, in the title facts
    assert "Terrain and traction" in texts["new"] and "dry-sand" in texts["new"]
    assert "slip_l.peak" in texts["new"] and "traction limited" in texts["new"]


def test_pdf_of_a_recording_without_run_columns(
    tmp_path: Path, combined_run: tuple[RunRecord, FloatArray]
) -> None:
    """A recording has six columns and no run rows: its report is written (it was a 500)."""
    record, _ = combined_run
    columns = ("t_s", "slope_deg", "T_d_l_Nm", "T_d_r_Nm", "omega_act_l_rad_s", "omega_act_r_rad_s")
    rec = RunRecord(
        meta={"run_id": "recording 1", "state": "recording"},
        profile=record.profile,
        bench=record.bench,
        summary={},
        columns=columns,
        chunks=lambda: iter(()),
    )
    write_run_pdf(rec, tmp_path / "rec.pdf")
    assert (tmp_path / "rec.pdf").read_bytes().startswith(b"%PDF")
