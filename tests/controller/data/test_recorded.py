"""Recorded-run CSV for model validation: a ``ddtv simulate --out`` file is a recording, other
column spellings work, missing or bad columns are one InputError naming them."""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.data.errors import InputError
from controller.data.recorded import load_recorded, parse_recorded
from controller.sim.run import SIM_COLUMNS

H = 0.002


def csv_text(header: Sequence[str], rows: Sequence[Sequence[float | str]]) -> str:
    lines = [",".join(header)]
    lines += [",".join(v if isinstance(v, str) else repr(float(v)) for v in r) for r in rows]
    return "\n".join(lines) + "\n"


def reject(source: str, text: str) -> InputError:
    with pytest.raises(InputError) as info:
        parse_recorded(source, text.encode())
    err = info.value
    assert err.source == source
    assert "\n" not in str(err)
    assert str(err) == f"{err.source}: {err.field}: {err.rule}"
    return err


def plain_rows(n: int) -> list[list[float]]:
    """t_s, slope_deg, T_d_l_Nm, T_d_r_Nm, omega_l_rad_s, omega_r_rad_s."""
    return [[k * H, 1.5, 1000.0 + k, 900.0 - k, 5.0 + 0.01 * k, 5.0 - 0.01 * k] for k in range(n)]


PLAIN = ("t_s", "slope_deg", "T_d_l_Nm", "T_d_r_Nm", "omega_l_rad_s", "omega_r_rad_s")


@pytest.fixture(scope="module")
def sim_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real ``ddtv simulate --out`` file over a short 2 s cycle."""
    folder = tmp_path_factory.mktemp("recorded")
    cycle = folder / "short.csv"
    rows = [[k * H, 4.0, 12.0 if k < 500 else 15.0] for k in range(1001)]
    cycle.write_text(csv_text(("t_s", "slope_deg", "v_target_kmh"), rows), encoding="utf-8")
    out = folder / "run.csv"
    with contextlib.redirect_stdout(io.StringIO()):
        code = main(["simulate", "--profile", "30t", "--cycle", str(cycle), "--out", str(out)])
    assert code == 0
    return out


# --- accepted recordings --------------------------------------------------------------------


def test_simulate_out_file_is_a_recording(sim_csv: Path) -> None:
    header = sim_csv.read_text(encoding="utf-8").partition("\n")[0].split(",")
    assert tuple(header) == SIM_COLUMNS
    table = np.loadtxt(sim_csv, delimiter=",", skiprows=1)
    col = {name: i for i, name in enumerate(SIM_COLUMNS)}
    rec = load_recorded(sim_csv)
    assert rec.t_s.shape == (1001,)
    np.testing.assert_array_equal(rec.t_s, table[:, col["t_s"]])
    np.testing.assert_array_equal(rec.slope_deg, 4.0)
    # the true drive torque is taken (first match), not the sensor reading
    np.testing.assert_array_equal(rec.drive_torque_nm[:, 0], table[:, col["T_d_l_Nm"]])
    np.testing.assert_array_equal(rec.drive_torque_nm[:, 1], table[:, col["T_d_r_Nm"]])
    # the measured speed wins over the actual one (second option before the third)
    np.testing.assert_array_equal(rec.omega_rad_s[:, 0], table[:, col["omega_meas_l_rad_s"]])
    np.testing.assert_array_equal(rec.omega_rad_s[:, 1], table[:, col["omega_meas_r_rad_s"]])
    assert rec.drive_torque_nm.shape == rec.omega_rad_s.shape == (1001, 2)
    # the run holds ~12 km/h at R = 0.286 m
    assert rec.omega_rad_s[0, 0] == pytest.approx(12 / 3.6 / 0.286, rel=1e-6)


def test_omega_l_r_columns_are_accepted_in_any_order() -> None:
    rows = plain_rows(6)
    order = [4, 2, 0, 5, 1, 3]
    header = [PLAIN[i] for i in order] + ["comment_code"]
    shuffled = [[r[i] for i in order] + [7.0] for r in rows]
    rec = parse_recorded("rec.csv", csv_text(header, shuffled).encode())
    expect = np.array(rows)
    np.testing.assert_allclose(rec.t_s, expect[:, 0])
    np.testing.assert_allclose(rec.slope_deg, expect[:, 1])
    np.testing.assert_allclose(rec.drive_torque_nm, expect[:, 2:4])
    np.testing.assert_allclose(rec.omega_rad_s, expect[:, 4:6])


def test_sensor_column_names_are_accepted() -> None:
    torque = ("T_d_meas_l_Nm", "T_d_meas_r_Nm")
    header = ("t_s", "slope_deg", *torque, "omega_act_l_rad_s", "omega_act_r_rad_s")
    rows = plain_rows(4)
    rec = parse_recorded("rec.csv", csv_text(header, rows).encode())
    np.testing.assert_allclose(rec.drive_torque_nm, np.array(rows)[:, 2:4])
    np.testing.assert_allclose(rec.omega_rad_s, np.array(rows)[:, 4:6])


def test_first_listed_speed_pair_wins() -> None:
    header = (*PLAIN, "omega_act_l_rad_s", "omega_act_r_rad_s")
    rows = [[*r, -1.0, -2.0] for r in plain_rows(3)]
    rec = parse_recorded("rec.csv", csv_text(header, rows).encode())
    np.testing.assert_allclose(rec.omega_rad_s, np.array(rows)[:, 4:6])


def test_recording_at_another_sample_rate() -> None:
    rows = [[k * 0.01, *r[1:]] for k, r in enumerate(plain_rows(3))]
    rec = parse_recorded("rec.csv", csv_text(PLAIN, rows).encode(), sample_rate_hz=100.0)
    np.testing.assert_allclose(rec.t_s, [0.0, 0.01, 0.02])


# --- rejected recordings --------------------------------------------------------------------


@pytest.mark.parametrize(
    "header",
    [
        ("t_s", "slope_deg", "T_d_l_Nm", "T_d_r_Nm"),
        ("t_s", "slope_deg", "T_d_l_Nm", "T_d_r_Nm", "omega_l_rad_s"),
        ("t_s", "slope_deg", "T_d_l_Nm", "T_d_r_Nm", "omega_l_rad_s", "omega_act_r_rad_s"),
        ("t_s", "slope_deg", "T_d_l_Nm", "T_d_r_Nm", "v_act_kmh", "speed_r"),
    ],
)
def test_missing_speed_columns_are_named(header: tuple[str, ...]) -> None:
    rows = [[k * H] + [1.0] * (len(header) - 1) for k in range(3)]
    err = reject("rec.csv", csv_text(header, rows))
    assert err.field == "bench speed"
    assert err.rule.startswith("required columns are missing: ")
    for name in ("omega_l_rad_s/omega_r_rad_s", "omega_meas_l_rad_s", "omega_act_r_rad_s"):
        assert name in err.rule


def test_missing_torque_columns_are_named() -> None:
    header = ("t_s", "slope_deg", "T_d_l_Nm", "omega_l_rad_s", "omega_r_rad_s")
    rows = [[k * H, 0.0, 1.0, 1.0, 1.0] for k in range(3)]
    err = reject("rec.csv", csv_text(header, rows))
    assert err.field == "drive torque"
    assert "T_d_l_Nm/T_d_r_Nm or T_d_meas_l_Nm/T_d_meas_r_Nm" in err.rule


@pytest.mark.parametrize("missing", ["t_s", "slope_deg"])
def test_missing_time_or_slope_is_named(missing: str) -> None:
    header = [h for h in PLAIN if h != missing]
    rows = [r[1:] if missing == "t_s" else [r[0], *r[2:]] for r in plain_rows(3)]
    err = reject("rec.csv", csv_text(header, rows))
    assert (err.field, err.rule) == (missing, "required column is missing")


def test_one_sample_is_not_a_recording() -> None:
    err = reject("rec.csv", csv_text(PLAIN, plain_rows(1)))
    assert (err.field, err.rule) == ("t_s", "a recording needs at least 2 samples")


def test_cycle_rules_apply_to_time_and_torque() -> None:
    rows = plain_rows(5)
    rows[3][0] = rows[2][0]
    err = reject("rec.csv", csv_text(PLAIN, rows))
    assert (err.field, err.rule) == ("t_s", "row 5: time must increase strictly")
    slow = [[k * 0.01, *r[1:]] for k, r in enumerate(plain_rows(5))]
    err = reject("rec.csv", csv_text(PLAIN, slow))
    assert (err.field, err.rule) == ("t_s", "sample rate is 100 Hz, must be 500 Hz")


def test_whole_skipped_periods_are_kept_and_other_steps_refused() -> None:
    """A run's CSV has no rows where its loop skipped deadlines: steps of whole periods are
    a recording (kept as they are; the replay holds through them), other steps are not."""
    rows = [r for k, r in enumerate(plain_rows(12)) if k not in (4, 8, 9)]
    rec = parse_recorded("rec.csv", csv_text(PLAIN, rows).encode())
    np.testing.assert_array_equal(rec.t_s, [r[0] for r in rows])
    assert np.diff(rec.t_s)[3] == pytest.approx(2 * H) and rec.t_s.shape[0] == 9
    odd = plain_rows(6)
    odd[3][0] += H / 2  # 1.5 periods after row 2
    err = reject("rec.csv", csv_text(PLAIN, odd))
    assert (err.field, err.rule) == (
        "t_s",
        "row 5: irregular time step 0.003 s, must be 0.002 s or a whole number of periods",
    )


def test_ragged_rows_are_rejected() -> None:
    rows: list[list[float | str]] = [list(r) for r in plain_rows(3)]
    rows[1] = rows[1][:-1]
    err = reject("rec.csv", csv_text(PLAIN, rows))
    assert err.field == "(rows)"
    assert err.rule.startswith("row 3: ")
    assert "5 values" in err.rule


def test_rows_shorter_than_the_header_are_an_input_error() -> None:
    rows = [r[:-1] for r in plain_rows(3)]
    err = reject("rec.csv", csv_text(PLAIN, rows))
    assert err.field == "(rows)"
    assert err.rule.startswith("row 2: ")


def test_header_only_recording_is_a_clean_input_error() -> None:
    # no numpy "input contained no data" warning may escape (pytest makes it an error)
    err = reject("rec.csv", ",".join(PLAIN) + "\n")
    assert (err.field, err.rule) == ("t_s", "a recording needs at least 2 samples")


@pytest.mark.parametrize("side", [0, 1])
@pytest.mark.parametrize("bad", ["nan", "inf"])
def test_non_finite_speed_names_its_column_and_row(side: int, bad: str) -> None:
    rows: list[list[float | str]] = [list(r) for r in plain_rows(4)]
    rows[2][4 + side] = bad
    err = reject("rec.csv", csv_text(PLAIN, rows))
    assert err.field == PLAIN[4 + side]
    assert err.rule == "row 4: value is not a finite number"


def test_bad_sensor_torque_names_the_files_column() -> None:
    header = (
        "t_s",
        "slope_deg",
        "T_d_meas_l_Nm",
        "T_d_meas_r_Nm",
        "omega_l_rad_s",
        "omega_r_rad_s",
    )
    rows: list[list[float | str]] = [list(r) for r in plain_rows(4)]
    rows[1][3] = "inf"
    err = reject("rec.csv", csv_text(header, rows))
    assert (err.field, err.rule) == ("T_d_meas_r_Nm", "row 3: value is not a finite number")


def test_nan_torque_is_rejected_with_its_row() -> None:
    rows: list[list[float | str]] = [list(r) for r in plain_rows(4)]
    rows[1][2] = "nan"
    err = reject("rec.csv", csv_text(PLAIN, rows))
    assert (err.field, err.rule) == ("T_d_l_Nm", "row 3: value is not a finite number")


def test_load_recorded_reports_a_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.csv"
    with pytest.raises(InputError) as info:
        load_recorded(path)
    assert str(info.value) == f"{path}: (file): no such file"


def test_load_recorded_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    path.write_text(csv_text(PLAIN[:4], [r[:4] for r in plain_rows(2)]), encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_recorded(path)
    assert info.value.source == str(path)
    assert info.value.field == "bench speed"
