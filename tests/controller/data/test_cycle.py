"""Cycle CSV: both header sets load, every broken rule is one InputError naming file, column and
rule; plus the synthetic cycle builder."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from controller.data import builtin
from controller.data.cycle import (
    REPLAY_COLUMNS,
    TARGET_COLUMNS,
    TURN_COLUMNS,
    check_turns,
    load_cycle,
    parse_cycle_csv,
    validate_cycle,
)
from controller.data.errors import InputError
from controller.data.synthetic import Segment, build_cycle, demanding_cycle

H = 0.002  # 500 Hz
TARGET = "t_s,slope_deg,v_target_kmh"
REPLAY = "t_s,slope_deg,T_d_l_Nm,T_d_r_Nm"


def fmt(value: float) -> str:
    return repr(float(value))


def csv_text(header: str, rows: Sequence[Sequence[float | str]]) -> str:
    lines = [header]
    lines += [",".join(v if isinstance(v, str) else fmt(v) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def target_rows(n: int, h: float = H, v: float = 10.0, slope: float = 0.0) -> list[list[float]]:
    return [[round(k * h, 9), slope, v] for k in range(n)]


def write(tmp_path: Path, text: str | bytes, name: str = "cycle.csv") -> Path:
    path = tmp_path / name
    if isinstance(text, str):
        path.write_text(text, encoding="utf-8")
    else:
        path.write_bytes(text)
    return path


def reject(path: Path, sample_rate_hz: float = 500.0) -> InputError:
    with pytest.raises(InputError) as info:
        load_cycle(path, sample_rate_hz)
    err = info.value
    assert err.source == str(path)
    assert "\n" not in str(err)
    assert str(err) == f"{err.source}: {err.field}: {err.rule}"
    return err


# --- valid cycles ---------------------------------------------------------------------------


def test_target_speed_cycle_loads(tmp_path: Path) -> None:
    rows = [[k * H, 2.0 * k, 5.0 + k] for k in range(5)]
    path = write(tmp_path, csv_text(TARGET, rows))
    c = load_cycle(path)
    assert c.kind == "target"
    assert c.name == str(path)
    assert c.n_samples == 5
    assert c.sample_time_s == pytest.approx(H)
    assert c.duration_s == pytest.approx(4 * H)
    assert c.drive_torque_nm is None
    assert c.v_target_kmh is not None
    np.testing.assert_allclose(c.t_s, [0, 0.002, 0.004, 0.006, 0.008])
    np.testing.assert_allclose(c.slope_deg, [0, 2, 4, 6, 8])
    np.testing.assert_allclose(c.v_target_kmh, [5, 6, 7, 8, 9])
    assert c.t_s.dtype == np.float64


def test_drive_torque_replay_cycle_loads(tmp_path: Path) -> None:
    rows = [[k * H, -3.0, 100.0 * k, -50.0 * k] for k in range(4)]
    path = write(tmp_path, csv_text(REPLAY, rows))
    c = load_cycle(path)
    assert c.kind == "replay"
    assert c.v_target_kmh is None
    assert c.drive_torque_nm is not None
    assert c.drive_torque_nm.shape == (4, 2)
    np.testing.assert_allclose(c.drive_torque_nm[:, 0], [0, 100, 200, 300])  # left
    np.testing.assert_allclose(c.drive_torque_nm[:, 1], [0, -50, -100, -150])  # right
    np.testing.assert_allclose(c.slope_deg, -3.0)


def test_sha256_is_the_digest_of_the_file_bytes(tmp_path: Path) -> None:
    path = write(tmp_path, csv_text(TARGET, target_rows(7)))
    c = load_cycle(path)
    assert c.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    # one changed byte changes the digest
    other = write(tmp_path, csv_text(TARGET, target_rows(7, v=11.0)), "other.csv")
    assert load_cycle(other).sha256 != c.sha256


def test_same_file_through_the_name_or_path_resolver(tmp_path: Path) -> None:
    path = write(tmp_path, csv_text(TARGET, target_rows(3)))
    a = load_cycle(path)
    b = builtin.load_cycle(str(path))
    assert (a.name, a.sha256, a.kind) == (b.name, b.sha256, b.kind)
    np.testing.assert_array_equal(a.t_s, b.t_s)


def test_time_may_start_anywhere(tmp_path: Path) -> None:
    rows = [[10.0 + k * H, 0.0, 1.0] for k in range(3)]
    c = load_cycle(write(tmp_path, csv_text(TARGET, rows)))
    assert c.t_s[0] == 10.0
    assert c.duration_s == pytest.approx(2 * H)


def test_crlf_bom_spaces_and_blank_trailing_lines_are_accepted(tmp_path: Path) -> None:
    text = "\ufeff t_s , slope_deg , v_target_kmh \r\n0, 1, 2\r\n0.002 ,1,3\r\n\r\n\r\n"
    path = write(tmp_path, text.encode("utf-8"))
    c = load_cycle(path)
    assert c.kind == "target"
    assert c.n_samples == 2
    assert c.v_target_kmh is not None
    np.testing.assert_allclose(c.v_target_kmh, [2, 3])


def test_other_sample_rate_when_asked_for(tmp_path: Path) -> None:
    path = write(tmp_path, csv_text(TARGET, target_rows(4, h=0.01)))
    c = load_cycle(path, sample_rate_hz=100.0)
    assert c.sample_time_s == pytest.approx(0.01)


def test_limits_themselves_are_allowed(tmp_path: Path) -> None:
    rows = [[0.0, 45.0, 150.0], [H, -45.0, -150.0]]
    load_cycle(write(tmp_path, csv_text(TARGET, rows)))
    rows_r = [[0.0, 0.0, 1e6, -1e6], [H, 0.0, 0.0, 0.0]]
    load_cycle(write(tmp_path, csv_text(REPLAY, rows_r), "r.csv"))


def test_time_jitter_below_one_microsecond_is_tolerated(tmp_path: Path) -> None:
    rows = target_rows(5)
    rows[2][0] += 0.5e-6
    assert load_cycle(write(tmp_path, csv_text(TARGET, rows))).n_samples == 5


def test_validate_cycle_takes_columns_directly() -> None:
    cols = {
        "t_s": np.array([0.0, H, 2 * H]),
        "slope_deg": np.zeros(3),
        "v_target_kmh": np.array([1.0, 2.0, 3.0]),
    }
    c = validate_cycle("in memory", cols, sha256="abc")
    assert (c.name, c.sha256, c.kind, c.n_samples) == ("in memory", "abc", "target", 3)


def test_header_sets_are_the_public_ones() -> None:
    assert TARGET_COLUMNS == ("t_s", "slope_deg", "v_target_kmh")
    assert TURN_COLUMNS == ("t_s", "slope_deg", "v_target_kmh", "curvature_1_m")
    assert REPLAY_COLUMNS == ("t_s", "slope_deg", "T_d_l_Nm", "T_d_r_Nm")


def test_a_cycle_with_curvature_loads_and_says_it_turns(tmp_path: Path) -> None:
    rows = [[k * H, 0.0, 10.0, 0.0 if k < 2 else -1 / 15] for k in range(5)]
    c = load_cycle(write(tmp_path, csv_text(",".join(TURN_COLUMNS), rows)))
    assert c.kind == "target" and c.turns
    assert c.curvature_1_m is not None
    np.testing.assert_allclose(c.curvature_1_m, [0, 0, -1 / 15, -1 / 15, -1 / 15])
    straight = [[k * H, 0.0, 10.0, 0.0] for k in range(5)]
    assert not load_cycle(write(tmp_path, csv_text(",".join(TURN_COLUMNS), straight))).turns
    assert not load_cycle(write(tmp_path, csv_text(TARGET, [r[:3] for r in straight]))).turns


def test_non_finite_curvature_is_rejected_with_its_row(tmp_path: Path) -> None:
    rows: list[list[float | str]] = [[k * H, 0.0, 10.0, 0.0] for k in range(4)]
    rows[2][3] = "nan"
    err = reject(write(tmp_path, csv_text(",".join(TURN_COLUMNS), rows)))
    assert (err.field, err.rule) == ("curvature_1_m", "row 4: value is not a finite number")


def test_turns_are_checked_against_the_tread() -> None:
    n = 5
    columns = {
        "t_s": np.arange(n) * H,
        "slope_deg": np.zeros(n),
        "v_target_kmh": np.full(n, 10.0),
        "curvature_1_m": np.array([0.0, 0.2, 0.78, -0.79, 0.0]),
    }
    cycle = validate_cycle("turns.csv", columns)
    check_turns(cycle, 2.5)  # 2 / 2.5 = 0.8 1/m: within
    with pytest.raises(InputError) as info:
        check_turns(cycle, 2.55)  # 2 / 2.55 = 0.784 1/m
    assert (info.value.field, info.value.rule) == (
        "curvature_1_m",
        "sample 3: |value| must be <= 2 / tread = 0.784314 1/m",
    )
    with pytest.raises(InputError, match="the profile needs a steering section"):
        check_turns(cycle, None)


# --- header errors --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("header", "field", "rule"),
    [
        ("t_s,slope_deg,speed_kmh", "speed_kmh", "unknown column"),
        ("t_s,slope_deg,v_target_kmh,grade", "grade", "unknown column"),
        ("time,slope_deg,v_target_kmh", "time", "unknown column"),
        ("t_s,v_target_kmh,v_target_kmh2", "v_target_kmh2", "unknown column"),
        ("t_s,slope_deg", "T_d_l_Nm", "required column is missing"),
        ("t_s,v_target_kmh", "slope_deg", "required column is missing"),
        ("slope_deg,v_target_kmh", "t_s", "required column is missing"),
        ("t_s,slope_deg,T_d_l_Nm", "T_d_r_Nm", "required column is missing"),
        ("t_s,slope_deg,T_d_r_Nm", "T_d_l_Nm", "required column is missing"),
    ],
)
def test_wrong_columns_are_named(tmp_path: Path, header: str, field: str, rule: str) -> None:
    n = len(header.split(","))
    rows = [[k * H] + [0.0] * (n - 1) for k in range(3)]
    err = reject(write(tmp_path, csv_text(header, rows)))
    assert (err.field, err.rule) == (field, rule)


@pytest.mark.parametrize(
    "header",
    [
        "slope_deg,t_s,v_target_kmh",  # right names, wrong order
        "t_s,slope_deg,v_target_kmh,T_d_l_Nm",  # a mix of both sets
        "t_s,slope_deg,T_d_l_Nm,T_d_r_Nm,v_target_kmh",
    ],
)
def test_header_must_be_exactly_one_set(tmp_path: Path, header: str) -> None:
    n = len(header.split(","))
    rows = [[k * H] * n for k in range(3)]
    err = reject(write(tmp_path, csv_text(header, rows)))
    assert err.field == "(header)"
    assert err.rule.startswith("columns must be exactly t_s, slope_deg, v_target_kmh or ")


@pytest.mark.parametrize(
    ("text", "rule"),
    [
        ("", "first line must name the columns"),
        ("\n0,0,0\n", "first line must name the columns"),
        ("t_s,,v_target_kmh\n0,0,0\n", "first line must name the columns"),
        ("t_s,slope_deg,v_target_kmh,\n0,0,0,\n", "first line must name the columns"),
        ("t_s,t_s,v_target_kmh\n0,0,0\n0.002,0,0\n", "duplicate column name"),
    ],
)
def test_header_line_itself(tmp_path: Path, text: str, rule: str) -> None:
    err = reject(write(tmp_path, text))
    assert (err.field, err.rule) == ("(header)", rule)


# --- row errors -----------------------------------------------------------------------------


def test_fewer_than_two_rows_is_rejected(tmp_path: Path) -> None:
    err = reject(write(tmp_path, csv_text(TARGET, target_rows(1))))
    assert (err.field, err.rule) == ("t_s", "a cycle needs at least 2 samples")


@pytest.mark.parametrize("text", [TARGET + "\n", TARGET, REPLAY + "\n\n\n"])
def test_header_only_is_an_input_error(tmp_path: Path, text: str) -> None:
    # (pytest turns numpy's "input contained no data" warning into an error, so this
    # also checks that none escapes)
    err = reject(write(tmp_path, text))
    assert (err.field, err.rule) == ("t_s", "a cycle needs at least 2 samples")


@pytest.mark.parametrize(
    ("rows", "row", "count"),
    [
        ([[0.0, 0.0], [H, 0.0]], 2, 2),  # every row one short
        ([[0.0, 0.0, 0.0, 1.0], [H, 0.0, 0.0, 1.0]], 2, 4),  # every row one too many
        ([[0.0, 0.0, 0.0], [H, 0.0]], 3, 2),  # ragged
        ([[0.0, 0.0, 0.0], [H, 0.0, 0.0], [2 * H, 0.0, 0.0, 9.0]], 4, 4),
    ],
)
def test_rows_with_the_wrong_number_of_values(
    tmp_path: Path, rows: list[list[float | str]], row: int, count: int
) -> None:
    err = reject(write(tmp_path, csv_text(TARGET, rows)))
    assert err.field == "(rows)"
    assert err.rule.startswith(f"row {row}: ")  # file line, header = 1
    assert f"{count} values" in err.rule and "3" in err.rule


@pytest.mark.parametrize("skipped", ["", "   ", "# comment"])
@pytest.mark.parametrize(
    ("bad_row", "field"),
    [("0.002,0", "(rows)"), ("0.002,0,nan", "v_target_kmh"), ("0.002,50,0", "slope_deg")],
)
def test_row_numbers_are_file_lines_after_a_skipped_line(
    tmp_path: Path, skipped: str, bad_row: str, field: str
) -> None:
    text = f"{TARGET}\n0,0,0\n{skipped}\n{bad_row}\n"  # the bad row is line 4
    err = reject(write(tmp_path, text))
    assert err.field == field
    assert err.rule.startswith("row 4: ")


@pytest.mark.parametrize("bad", ["fast", "", "1,5", "0x10"])
def test_values_that_are_not_numbers_are_row_errors(tmp_path: Path, bad: str) -> None:
    rows: list[list[float | str]] = [list(r) for r in target_rows(4)]
    rows[2][1] = bad
    err = reject(write(tmp_path, csv_text(TARGET, rows)))
    assert err.field == "(rows)"
    assert err.rule.startswith("row 4: ")


def test_wrong_delimiter_is_a_row_error(tmp_path: Path) -> None:
    err = reject(write(tmp_path, "t_s;slope_deg;v_target_kmh\n0;0;0\n0.002;0;0\n"))
    # the whole header is read as one column, and "0;0;0" is not a number
    assert err.field == "(rows)"
    assert err.rule.startswith("row 2: ")


@pytest.mark.parametrize("column", [0, 1, 2])
@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_non_finite_values_are_rejected_with_their_row(
    tmp_path: Path, column: int, bad: str
) -> None:
    rows: list[list[float | str]] = [list(r) for r in target_rows(5)]
    rows[3][column] = bad  # file line 5 (header is line 1)
    err = reject(write(tmp_path, csv_text(TARGET, rows)))
    assert err.field == TARGET_COLUMNS[column]
    assert err.rule == "row 5: value is not a finite number"


def test_nan_torque_in_a_replay_is_rejected(tmp_path: Path) -> None:
    rows: list[list[float | str]] = [[k * H, 0.0, 10.0, 10.0] for k in range(4)]
    rows[1][3] = "nan"
    err = reject(write(tmp_path, csv_text(REPLAY, rows)))
    assert (err.field, err.rule) == ("T_d_r_Nm", "row 3: value is not a finite number")


@pytest.mark.parametrize("t3", [0.004, 0.003, 0.0])
def test_time_must_increase_strictly(tmp_path: Path, t3: float) -> None:
    rows = target_rows(6)
    rows[3][0] = t3  # equal to, or before, the sample on line 4
    err = reject(write(tmp_path, csv_text(TARGET, rows)))
    assert err.field == "t_s"
    assert err.rule == "row 5: time must increase strictly"


def test_irregular_time_step_is_rejected_with_its_row(tmp_path: Path) -> None:
    rows = target_rows(20)
    for r in rows[10:]:
        r[0] = round(r[0] + 0.001, 9)  # one step of 3 ms into line 12
    err = reject(write(tmp_path, csv_text(TARGET, rows)))
    assert err.field == "t_s"
    assert err.rule == "row 12: irregular time step 0.003 s, must be 0.002 s"


def test_jitter_above_one_microsecond_is_rejected(tmp_path: Path) -> None:
    rows = target_rows(5)
    rows[2][0] += 2e-6
    err = reject(write(tmp_path, csv_text(TARGET, rows)))
    assert err.field == "t_s"
    assert err.rule.startswith("row 4: irregular time step")


def test_100_hz_file_reports_its_sample_rate(tmp_path: Path) -> None:
    err = reject(write(tmp_path, csv_text(TARGET, target_rows(50, h=0.01))))
    assert (err.field, err.rule) == ("t_s", "sample rate is 100 Hz, must be 500 Hz")


def test_500_hz_file_on_a_1000_hz_bench_is_rejected(tmp_path: Path) -> None:
    err = reject(write(tmp_path, csv_text(TARGET, target_rows(50))), sample_rate_hz=1000.0)
    assert (err.field, err.rule) == ("t_s", "sample rate is 500 Hz, must be 1000 Hz")


@pytest.mark.parametrize("slope", [45.01, -46.0, 90.0])
def test_slope_beyond_45_degrees_is_rejected(tmp_path: Path, slope: float) -> None:
    rows = target_rows(4)
    rows[2][1] = slope
    err = reject(write(tmp_path, csv_text(TARGET, rows)))
    assert (err.field, err.rule) == ("slope_deg", "row 4: |value| must be <= 45")


def test_slope_beyond_45_degrees_in_a_replay_is_rejected(tmp_path: Path) -> None:
    rows = [[k * H, 50.0, 0.0, 0.0] for k in range(3)]
    err = reject(write(tmp_path, csv_text(REPLAY, rows)))
    assert (err.field, err.rule) == ("slope_deg", "row 2: |value| must be <= 45")


def test_target_speed_beyond_150_kmh_is_rejected(tmp_path: Path) -> None:
    rows = target_rows(3)
    rows[1][2] = -150.5
    err = reject(write(tmp_path, csv_text(TARGET, rows)))
    assert (err.field, err.rule) == ("v_target_kmh", "row 3: |value| must be <= 150")


def test_drive_torque_beyond_1e6_is_rejected(tmp_path: Path) -> None:
    rows = [[k * H, 0.0, 0.0, 0.0] for k in range(3)]
    rows[2][2] = 2e6
    err = reject(write(tmp_path, csv_text(REPLAY, rows)))
    assert (err.field, err.rule) == ("T_d_l_Nm", "row 4: |value| must be <= 1e+06")


def test_parse_cycle_csv_names_the_given_source() -> None:
    data = csv_text(TARGET, target_rows(1)).encode()
    with pytest.raises(InputError) as info:
        parse_cycle_csv("upload #3", data)
    assert str(info.value) == "upload #3: t_s: a cycle needs at least 2 samples"


# --- synthetic cycles -----------------------------------------------------------------------


def test_build_cycle_sample_count_and_time() -> None:
    c = build_cycle("syn", [Segment(1.0, 10.0), Segment(0.5, 20.0), Segment(0.25, 0.0)])
    assert c.name == "syn"
    assert c.kind == "target"
    assert c.n_samples == 500 + 250 + 125
    np.testing.assert_allclose(c.t_s, np.arange(875) * H)
    assert c.sha256 == ""


def test_build_cycle_at_another_sample_rate() -> None:
    c = build_cycle("syn", [Segment(2.0, 5.0)], sample_rate_hz=100.0)
    assert c.n_samples == 200
    assert c.sample_time_s == pytest.approx(0.01)


def test_step_segments_jump_at_their_start() -> None:
    c = build_cycle("steps", [Segment(1.0, 10.0), Segment(1.0, 30.0)], v0_kmh=5.0)
    v = c.v_target_kmh
    assert v is not None
    # a step ignores v0 and the previous value: the whole segment holds v_kmh
    np.testing.assert_array_equal(v[:500], 10.0)
    np.testing.assert_array_equal(v[500:], 30.0)


def test_ramp_moves_linearly_from_the_previous_value_then_holds() -> None:
    c = build_cycle("ramp", [Segment(1.0, 10.0), Segment(2.0, 30.0, ramp_s=1.0)])
    v = c.v_target_kmh
    assert v is not None
    seg = v[500:]
    assert seg[0] == pytest.approx(10.0)  # starts at the previous segment's value
    tau = np.arange(500) * H
    np.testing.assert_allclose(seg[:500], 10.0 + 20.0 * tau / 1.0)
    np.testing.assert_allclose(seg[500:], 30.0)  # reached after ramp_s, then held
    assert np.all(np.diff(seg) >= 0)


def test_ramp_from_v0() -> None:
    c = build_cycle("ramp", [Segment(1.0, 0.0, ramp_s=0.5)], v0_kmh=20.0)
    v = c.v_target_kmh
    assert v is not None
    assert v[0] == 20.0
    assert v[125] == pytest.approx(10.0)  # half-way through the ramp
    np.testing.assert_allclose(v[250:], 0.0)


def test_ramp_longer_than_its_segment_continues_from_where_it_stopped() -> None:
    c = build_cycle("long ramp", [Segment(1.0, 20.0, ramp_s=2.0), Segment(1.0, 20.0, ramp_s=1.0)])
    v = c.v_target_kmh
    assert v is not None
    # the first segment stops half-way (about 10 km/h); the next one must not jump to 20
    assert v[499] == pytest.approx(20.0 * 499 * H / 2.0)
    assert v[500] == pytest.approx(v[499])
    assert abs(v[500] - v[499]) < 0.1
    assert v[-1] == pytest.approx(20.0 - (20.0 - v[499]) * H)  # reached only at the end


def test_slope_steps_per_segment() -> None:
    c = build_cycle(
        "hills",
        [Segment(1.0, 12.0, 4.0), Segment(0.5, 12.0, 8.0, ramp_s=0.2), Segment(0.5, 12.0)],
    )
    np.testing.assert_array_equal(c.slope_deg[:500], 4.0)
    np.testing.assert_array_equal(c.slope_deg[500:750], 8.0)  # no ramp on the slope
    np.testing.assert_array_equal(c.slope_deg[750:], 0.0)


def test_build_cycle_validates_its_result() -> None:
    with pytest.raises(InputError) as info:
        build_cycle("steep", [Segment(1.0, 10.0, slope_deg=50.0)])
    assert (info.value.source, info.value.field) == ("steep", "slope_deg")
    with pytest.raises(InputError) as short:
        build_cycle("short", [Segment(0.002, 10.0)])
    assert short.value.rule == "a cycle needs at least 2 samples"


def test_demanding_cycle_is_150_s_per_repeat_and_valid() -> None:
    one = demanding_cycle()
    two = demanding_cycle(repeat=2)
    assert one.n_samples == 150 * 500
    assert two.n_samples == 2 * one.n_samples
    assert one.v_target_kmh is not None and two.v_target_kmh is not None
    np.testing.assert_array_equal(two.v_target_kmh[: one.n_samples], one.v_target_kmh)
    assert one.slope_deg.min() == -12.0  # it has downhill sections
    assert one.v_target_kmh.max() == 40.0
