"""The report figures: decimated curves from one streamed pass, PNGs without pyplot."""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Iterator

import numpy as np
import pytest

from controller.analysis.mu import mu_filtered_pct
from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.data.rundata import COL
from server.reports import figures
from server.reports.pdf_kit import png_size
from server.reports.record import FloatArray, RunRecord
from server.reports.series import RunSeries, collect_series
from server.reports.validation import validate_run

R_KMH = 0.286 * 3.6


@pytest.fixture(scope="module")
def series(combined_run: tuple[RunRecord, FloatArray]) -> RunSeries:
    return collect_series(combined_run[0])


def test_short_run_keeps_every_sample(
    series: RunSeries, combined_run: tuple[RunRecord, FloatArray]
) -> None:
    _, data = combined_run
    assert series.samples == data.shape[0]
    assert series.speed_unit == "km/h"
    t, v = series.speed_left
    np.testing.assert_array_equal(t, data[:, COL["t_s"]])
    np.testing.assert_allclose(v, data[:, COL["omega_act_l_rad_s"]] * R_KMH, rtol=1e-15)
    t, torque = series.torque_ref_nm
    np.testing.assert_array_equal(torque, data[:, COL["T_ref_total_Nm"]])
    raw = data[:, COL["mu_pct"]]
    np.testing.assert_array_equal(series.mu_raw_pct[1], raw[~np.isnan(raw)])


def test_filtered_mu_is_the_summary_filter(
    series: RunSeries, combined_run: tuple[RunRecord, FloatArray]
) -> None:
    record, data = combined_run
    whole = mu_filtered_pct(data[:, COL["T_ref_total_Nm"]], data[:, COL["T_act_total_Nm"]], 500.0)
    t, mu = series.mu_filtered_pct
    keep = ~np.isnan(whole)
    np.testing.assert_array_equal(t, data[keep, COL["t_s"]])
    np.testing.assert_allclose(mu, whole[keep], rtol=0, atol=1e-9)
    # the summary's share within 2 % is this filtered mu's
    share = float(np.mean(np.abs(mu) <= 2.0))
    assert share == pytest.approx(record.summary["mu"]["filtered"]["within_2pct"], abs=1e-12)


def long_record(record: RunRecord, data: FloatArray, repeats: int) -> RunRecord:
    """``data`` repeated ``repeats`` times with time and sample index shifted, streamed."""
    n = data.shape[0]
    span = n * 0.002
    i_t, i_k = record.columns.index("t_s"), record.columns.index("k")

    def chunks() -> Iterator[FloatArray]:
        for r in range(repeats):
            block = data.copy()
            block[:, i_t] += r * span
            block[:, i_k] += r * n
            yield block

    return dataclasses.replace(record, chunks=chunks)


def test_long_run_is_bounded_and_keeps_extremes(
    combined_run: tuple[RunRecord, FloatArray],
) -> None:
    record, data = combined_run
    spiked = data.copy()
    spiked[1234, COL["T_act_total_Nm"]] = 1e6  # one sample in 150,000
    s = collect_series(long_record(record, spiked, 75), max_buckets=500)
    assert s.samples == 75 * data.shape[0]
    for curve in (s.speed_left, s.torque_act_nm, s.mu_raw_pct, s.mu_filtered_pct, s.slope_deg):
        assert curve[0].size <= 4 * 500 + 2
    assert s.torque_act_nm[1].max() == 1e6
    assert s.speed_ref[0][-1] == pytest.approx(75 * data.shape[0] * 0.002 - 0.002)


def test_pngs_without_pyplot(series: RunSeries) -> None:
    for draw in (
        figures.speed_figure,
        figures.torque_figure,
        figures.mu_figure,
        figures.slope_figure,
    ):
        png = draw(series)
        width, height = png_size(png)
        assert width == figures.WIDTH_IN * figures.DPI
        assert 200 < height < 1000
    if "matplotlib.pyplot" in sys.modules:  # another test may use pyplot: leave it no figure
        import matplotlib.pyplot as plt

        assert plt.get_fignums() == []


def test_mu_scale_fits_the_filtered_mu_within_limits(series: RunSeries) -> None:
    peak = float(np.max(np.abs(series.mu_filtered_pct[1])))
    scale = figures.mu_scale_pct(series)
    assert figures.MU_MIN_SCALE_PCT <= scale <= figures.MU_MAX_SCALE_PCT
    assert scale >= min(peak, figures.MU_MAX_SCALE_PCT)


def test_validation_figure(
    p30: VehicleProfile, combined_bench: BenchConfig, combined_run: tuple[RunRecord, FloatArray]
) -> None:
    record, _ = combined_run
    v = validate_run(p30, combined_bench, record.chunks, record.columns)
    curves = figures.validation_curves(v, 0.286)
    np.testing.assert_allclose(curves[1][1], v.recorded_rad_s[:, 0] * R_KMH)
    np.testing.assert_allclose(
        curves[4][1], (v.simulated_rad_s[:, 0] - v.recorded_rad_s[:, 0]) * R_KMH, atol=1e-12
    )
    assert png_size(figures.validation_figure(v, 0.286))[0] == 1050


def test_failed_run_has_nothing_to_plot(failed_run: RunRecord) -> None:
    s = collect_series(failed_run)
    assert s.samples == 0
    assert not figures.has_points(s.speed_left)
