"""The recorder: the run file complete and on disk before anyone hears of a row, the load
columns as the batch computes them whatever the blocks, the analysis over the cycle only."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.analysis.load import LoadModel
from controller.data.builtin import load_bench, load_profile
from controller.data.rundata import COL, RUN_COLUMNS, RUN_FILE_COLUMNS, VEHICLE_COLUMNS
from controller.rt.recorder import Recorder
from controller.sim import simulate
from controller.vocabulary import RunStateCode
from tests.controller.rt.conftest import part_of

CYCLE_S = 6.0
STOP_ROWS = 150  # after the cycle: the stop ramp's rows (run_state stopping)
BLOCKS = (1, 24, 300, 7, 1000, 2, 611)  # uneven, then the rest in one
LOAD_COLUMNS = ("T_ref_total_Nm", "mu_pct")


@pytest.fixture(scope="module")
def batch() -> np.ndarray:
    """A batch run of the first seconds of ``slopes``: its rows with the load columns the
    batch simulator completed."""
    chunks: list[np.ndarray] = []
    simulate(
        load_profile("30t"), load_bench("paper"), part_of("slopes", CYCLE_S), sink=chunks.append
    )
    return np.vstack(chunks)


def raw_rows(batch: np.ndarray) -> np.ndarray:
    """The batch's rows as the loop hands them over: run-file columns, the load columns
    empty, run state running for the cycle, then stopping rows holding the last state."""
    n = batch.shape[0]
    rows = np.zeros((n + STOP_ROWS, len(RUN_FILE_COLUMNS)))
    vehicle = RUN_FILE_COLUMNS.index(VEHICLE_COLUMNS[0])  # after the worker's own columns
    rows[:n, : len(RUN_COLUMNS)] = batch[:, : len(RUN_COLUMNS)]
    rows[n:, : len(RUN_COLUMNS)] = batch[-1, : len(RUN_COLUMNS)]
    rows[:n, vehicle:] = batch[:, len(RUN_COLUMNS) :]
    rows[n:, vehicle:] = batch[-1, len(RUN_COLUMNS) :]
    rows[n:, COL["t_s"]] = batch[-1, COL["t_s"]] + 0.002 * np.arange(1, STOP_ROWS + 1)
    for name in LOAD_COLUMNS:
        rows[:, COL[name]] = np.nan
    rows[:, RUN_FILE_COLUMNS.index("k")] = np.arange(n + STOP_ROWS)
    state = RUN_FILE_COLUMNS.index("run_state")
    rows[:n, state] = RunStateCode.RUNNING
    rows[n:, state] = RunStateCode.STOPPING
    return rows


def recorder(path: Path, **kw: object) -> Recorder:
    profile = load_profile("30t")
    rec = Recorder(path, profile, load_bench("paper"), LoadModel.from_profile(profile), **kw)  # type: ignore[arg-type]
    rec.start()
    return rec


def feed(rec: Recorder, rows: np.ndarray) -> None:
    at = 0
    for size in BLOCKS:
        rec.put(rows[at : at + size].copy())
        at += size
    rec.put(rows[at:].copy())
    rec.finish()


def read_run_file(path: Path) -> np.ndarray:
    with path.open() as f:
        assert f.readline().strip().split(",") == list(RUN_FILE_COLUMNS)
    return np.atleast_2d(np.loadtxt(path, delimiter=",", skiprows=1))


def test_every_row_is_written_with_the_load_columns_the_batch_computes(
    tmp_path: Path, batch: np.ndarray
) -> None:
    rows = raw_rows(batch)
    rec = recorder(tmp_path / "run.csv")
    feed(rec, rows)
    assert rec.error is None
    written = read_run_file(tmp_path / "run.csv")
    assert written.shape == rows.shape
    assert rec.rows_written == rows.shape[0]
    # the columns the loop gave are kept as given (the file's %.9g)
    given = [i for i, name in enumerate(RUN_FILE_COLUMNS) if name not in LOAD_COLUMNS]
    np.testing.assert_allclose(written[:, given], rows[:, given], rtol=1e-8, atol=1e-12)
    # T_ref needs the next sample's speed: the last cycle row is completed by the first stop
    # row here, by the backward difference in the batch; the rows before agree whatever the
    # block boundaries
    n = batch.shape[0] - 1
    t_ref = COL["T_ref_total_Nm"]
    np.testing.assert_allclose(written[:n, t_ref], batch[:n, t_ref], rtol=1e-8, atol=1e-6)
    mu = COL["mu_pct"]
    assert np.array_equal(np.isnan(written[:n, mu]), np.isnan(batch[:n, mu]))
    ok = ~np.isnan(batch[:n, mu])
    np.testing.assert_allclose(written[:n, mu][ok], batch[:n, mu][ok], rtol=1e-7, atol=1e-7)


def test_the_analysis_covers_the_cycle_rows_only(tmp_path: Path, batch: np.ndarray) -> None:
    rec = recorder(tmp_path / "run.csv")
    feed(rec, raw_rows(batch))
    assert rec.cycle_rows == batch.shape[0]
    mu = batch[:, COL["mu_pct"]]
    included = mu[~np.isnan(mu)]
    share = np.count_nonzero(np.abs(included) <= 2.0) / included.size
    assert rec.running_within_2pct() == pytest.approx(share, abs=1e-12)
    result = rec.result()
    assert result["mu"]["raw"]["n_included"] == included.size


def test_rows_are_on_disk_before_the_telemetry_hears_of_them(
    tmp_path: Path, batch: np.ndarray
) -> None:
    path = tmp_path / "run.csv"
    told = 0
    on_disk_when_told: list[bool] = []

    def telemetry(block: np.ndarray) -> None:
        nonlocal told
        told += block.shape[0]
        with path.open() as f:
            on_disk_when_told.append(sum(1 for _ in f) - 1 >= told)

    rec = recorder(path, on_rows=telemetry)
    feed(rec, raw_rows(batch))
    assert on_disk_when_told and all(on_disk_when_told)
    assert told == rec.rows_written


def test_a_failing_telemetry_sink_never_stops_the_record(tmp_path: Path, batch: np.ndarray) -> None:
    def broken(block: np.ndarray) -> None:
        raise RuntimeError("the server link is down")

    rows = raw_rows(batch)
    rec = recorder(tmp_path / "run.csv", on_rows=broken)
    feed(rec, rows)
    assert rec.error is None
    assert read_run_file(tmp_path / "run.csv").shape[0] == rows.shape[0]


def test_nothing_before_the_first_row(tmp_path: Path) -> None:
    rec = recorder(tmp_path / "run.csv")
    assert rec.running_within_2pct() is None
    rec.finish()
    assert rec.rows_written == 0
    assert (tmp_path / "run.csv").read_text().splitlines() == [",".join(RUN_FILE_COLUMNS)]
