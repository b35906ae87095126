"""Units from column names; picking columns by name."""

from __future__ import annotations

import numpy as np
import pytest

from controller.data.rundata import RUN_FILE_COLUMNS
from server.reports.columns import column_indices, read_columns, unit_of
from tests.server.reports.builders import chunk_source


@pytest.mark.parametrize(
    ("name", "unit"),
    [
        ("t_s", "s"),
        ("omega_act_l_rad_s", "rad/s"),
        ("T_D_cmd_r_Nm", "Nm"),
        ("v_target_kmh", "km/h"),
        ("slope_deg", "deg"),
        ("mu_pct", "%"),
        ("curvature_1_m", "1/m"),
        ("s_m", "m"),
        ("thrust_l_N", "N"),
        ("v_vehicle_kmh", "km/h"),
        ("slip_r", ""),
        ("k", ""),
        ("run_state", ""),
        ("drive_status_l", ""),
    ],
)
def test_unit_from_suffix(name: str, unit: str) -> None:
    assert unit_of(name) == unit


def test_every_run_file_column_with_a_unit_suffix_gets_one() -> None:
    unitless = {"k", "run_state", "drive_status_l", "drive_status_r", "slip_l", "slip_r"}
    unitless |= {"terrain"}
    for name in RUN_FILE_COLUMNS:
        assert (unit_of(name) == "") == (name in unitless), name


def test_missing_column_is_named() -> None:
    with pytest.raises(ValueError, match="no column omega_x, y_s"):
        column_indices(("t_s", "a"), ("t_s", "omega_x", "y_s"))


def test_read_columns_joins_chunks_in_order() -> None:
    data = np.arange(30.0).reshape(10, 3)
    out = read_columns(chunk_source(data, 4), ("a", "b", "c"), ("c", "a"))
    np.testing.assert_array_equal(out["c"], data[:, 2])
    np.testing.assert_array_equal(out["a"], data[:, 0])
    assert out["a"].flags["C_CONTIGUOUS"]
