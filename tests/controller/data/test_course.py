"""Course CSV (grade, speed, curvature and terrain by distance): each rule one InputError
naming file, column and rule; lookups and the nominal duration against hand values; the
built-in course ``sand-hill``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from controller.data import builtin
from controller.data.course import (
    V_FLOOR_KMH,
    Course,
    course_csv,
    is_course,
    load_course,
    parse_course_csv,
    write_course_csv,
)
from controller.data.errors import InputError

HEADER = "s_m,slope_deg,v_target_kmh,curvature_1_m,terrain"
HAND = """s_m,slope_deg,v_target_kmh,curvature_1_m,terrain
0,0,36,0,hard
100,2,36,0.01,hard
# the sand starts at 200 m
200,4,72,0,dry-sand

300,-2,0,-0.02,snow
"""
"""A hand-made course: 10 m/s, then 10 to 20 m/s, then 20 m/s down to a stop."""


def write(tmp_path: Path, text: str, name: str = "course.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def reject(tmp_path: Path, text: str, file_terrains: tuple[str, ...] = ()) -> InputError:
    path = write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_course(path, file_terrains)
    err = info.value
    assert err.source == str(path)
    assert "\n" not in str(err)
    assert str(err) == f"{err.source}: {err.field}: {err.rule}"
    return err


@pytest.fixture
def hand(tmp_path: Path) -> Course:
    return load_course(write(tmp_path, HAND))


# --- valid courses --------------------------------------------------------------------------


def test_a_course_loads_with_every_column(hand: Course, tmp_path: Path) -> None:
    assert hand.name == str(tmp_path / "course.csv")
    assert hand.n_rows == 4
    assert hand.length_m == 300.0
    np.testing.assert_array_equal(hand.s_m, [0, 100, 200, 300])
    np.testing.assert_array_equal(hand.slope_deg, [0, 2, 4, -2])
    np.testing.assert_array_equal(hand.v_target_kmh, [36, 36, 72, 0])
    assert hand.curvature_1_m is not None
    np.testing.assert_array_equal(hand.curvature_1_m, [0, 0.01, 0, -0.02])
    assert hand.terrain == ("hard", "hard", "dry-sand", "snow")
    # the built-ins' run-data codes (controller/data/terrain.py)
    np.testing.assert_array_equal(hand.terrain_code, [0, 0, 1, 5])
    assert hand.terrains == {0: "hard", 1: "dry-sand", 5: "snow"}
    assert len(hand.sha256) == 64
    with pytest.raises(ValueError, match="read-only"):
        hand.slope_deg[0] = 1.0


@pytest.mark.parametrize(
    "header",
    [
        "s_m,slope_deg,v_target_kmh",
        "s_m,slope_deg,v_target_kmh,curvature_1_m",
        "s_m,slope_deg,v_target_kmh,terrain",
    ],
)
def test_the_optional_columns_may_be_left_out(tmp_path: Path, header: str) -> None:
    extra = {"curvature_1_m": "0.005", "terrain": "snow"}
    names = header.split(",")
    rows = [",".join([s, "1.5", "20", *(extra[n] for n in names[3:])]) for s in ("0", "10", "25")]
    course = load_course(write(tmp_path, "\n".join([header, *rows]) + "\n"))
    assert course.length_m == 25.0
    if "curvature_1_m" in names:
        assert course.curvature_1_m_at(12.0) == pytest.approx(0.005)
    else:
        assert course.curvature_1_m is None
        assert course.curvature_1_m_at(12.0) == 0.0  # no column: straight
        np.testing.assert_array_equal(course.curvature_1_m_at(np.array([1.0, 2.0])), [0, 0])
    # no terrain column: hard ground everywhere
    assert course.terrain_at(12.0) == ("snow" if "terrain" in names else "hard")


def test_a_terrain_uploaded_with_the_course_is_known(tmp_path: Path) -> None:
    text = "s_m,slope_deg,v_target_kmh,terrain\n0,0,10,my-mud\n5,0,10,snow\n9,0,10,my-sand\n"
    course = load_course(write(tmp_path, text), file_terrains={"my-sand", "my-mud"})
    # file terrains get codes from 100 on, in the order the course first uses them
    np.testing.assert_array_equal(course.terrain_code, [100, 5, 101])
    assert course.terrains == {100: "my-mud", 5: "snow", 101: "my-sand"}
    assert builtin.load_course(str(tmp_path / "course.csv"), {"my-sand", "my-mud"}).terrains == (
        course.terrains
    )


def test_is_course_tells_a_course_from_a_time_cycle() -> None:
    assert is_course("s_m,slope_deg,v_target_kmh")
    assert is_course("\ufeffs_m , slope_deg,v_target_kmh,terrain")
    assert is_course(["s_m", "slope_deg", "v_target_kmh"])
    assert not is_course("t_s,slope_deg,v_target_kmh")
    assert not is_course("t_s,slope_deg,T_d_l_Nm,T_d_r_Nm")
    assert not is_course("")
    assert not is_course([])


# --- lookups --------------------------------------------------------------------------------


def test_numbers_are_interpolated_linearly_in_distance(hand: Course) -> None:
    assert hand.slope_deg_at(50.0) == pytest.approx(1.0)
    assert hand.slope_deg_at(150.0) == pytest.approx(3.0)
    assert hand.slope_deg_at(275.0) == pytest.approx(4.0 - 6.0 * 0.75)
    assert hand.v_target_kmh_at(150.0) == pytest.approx(54.0)
    assert hand.v_target_kmh_at(290.0) == pytest.approx(7.2)
    assert hand.curvature_1_m_at(130.0) == pytest.approx(0.007)
    assert hand.curvature_1_m_at(250.0) == pytest.approx(-0.01)
    # at a row exactly its value; before 0 and past the end the end rows hold
    assert hand.slope_deg_at(200.0) == 4.0
    assert hand.slope_deg_at(-5.0) == 0.0
    assert hand.slope_deg_at(1e6) == -2.0
    assert hand.v_target_kmh_at(400.0) == 0.0
    s = np.array([0.0, 50.0, 150.0, 250.0])
    np.testing.assert_allclose(hand.slope_deg_at(s), [0.0, 1.0, 3.0, 1.0])
    assert isinstance(hand.slope_deg_at(50.0), float)


def test_terrain_is_the_segments_from_the_row_at_or_before(hand: Course) -> None:
    assert hand.terrain_at(0.0) == "hard"
    assert hand.terrain_at(199.999) == "hard"
    assert hand.terrain_at(200.0) == "dry-sand"
    assert hand.terrain_at(299.9) == "dry-sand"
    assert hand.terrain_at(300.0) == "snow"
    assert hand.terrain_at(5000.0) == "snow"  # past the end: the last row's
    assert hand.terrain_at(-1.0) == "hard"  # before the start: the first row's
    assert hand.terrain_code_at(250.0) == 1
    np.testing.assert_array_equal(
        hand.terrain_code_at(np.array([10.0, 200.0, 250.0, 310.0])), [0, 1, 1, 5]
    )


def test_nominal_duration_against_the_hand_value(hand: Course) -> None:
    v = [10.0, 10.0, 20.0, 0.0]  # m/s at the rows
    floor = V_FLOOR_KMH / 3.6
    constant = 100.0 / v[0]  # 10 s
    accelerating = 100.0 * math.log(v[2] / v[1]) / (v[2] - v[1])  # 6.931 s
    # 20 m/s down to 0 over 100 m: above the floor until 100 (20 - f) / 20 m, then crawling
    above_m = 100.0 * (v[2] - floor) / v[2]
    stopping = above_m * math.log(v[2] / floor) / (v[2] - floor) + (100.0 - above_m) / floor
    expected = constant + accelerating + stopping
    assert expected == pytest.approx(43.3148, abs=1e-4)
    assert hand.nominal_duration_s() == pytest.approx(expected, rel=1e-12)
    # a floor of 72 km/h (20 m/s): every segment counts at 20 m/s
    assert hand.nominal_duration_s(floor_kmh=72.0) == pytest.approx(200.0 / 20.0 + 100.0 / 20.0)


def test_nominal_duration_of_a_constant_speed_course(tmp_path: Path) -> None:
    text = "s_m,slope_deg,v_target_kmh\n0,0,18\n1000,5,18\n2500,0,18\n"
    assert load_course(write(tmp_path, text)).nominal_duration_s() == pytest.approx(500.0)


# --- writing --------------------------------------------------------------------------------


def test_written_course_reads_back_the_same(hand: Course, tmp_path: Path) -> None:
    out = tmp_path / "again.csv"
    write_course_csv(hand, out)
    assert out.read_bytes() == course_csv(hand)
    again = load_course(out)
    for name in ("s_m", "slope_deg", "v_target_kmh", "curvature_1_m", "terrain_code"):
        np.testing.assert_array_equal(getattr(again, name), getattr(hand, name))
    assert again.terrains == hand.terrains
    assert out.read_text(encoding="utf-8").splitlines()[0] == HEADER


def test_a_course_without_curvature_is_written_without_it(tmp_path: Path) -> None:
    course = load_course(write(tmp_path, "s_m,slope_deg,v_target_kmh\n0,1,10\n7.5,2,12\n"))
    assert course_csv(course) == b"s_m,slope_deg,v_target_kmh,terrain\n0,1,10,hard\n7.5,2,12,hard\n"


# --- each rule, named -----------------------------------------------------------------------


def rows(*lines: str, header: str = "s_m,slope_deg,v_target_kmh,terrain") -> str:
    return "\n".join([header, *lines]) + "\n"


BROKEN = {
    "empty file": ("", "(header)", "first line must name the columns"),
    "unknown column": (
        rows("0,0,10,hard", header="s_m,slope_deg,v_target_kmh,grip"),
        "grip",
        "unknown column",
    ),
    "missing column": (rows("0,0", "1,0", header="s_m,slope_deg"), "v_target_kmh", "required"),
    "columns out of order": (
        rows("0,10,0", "1,10,0", header="s_m,v_target_kmh,slope_deg"),
        "(header)",
        "columns must be s_m, slope_deg, v_target_kmh, then optionally curvature_1_m",
    ),
    "a time cycle": (
        rows("0,0,10", "0.002,0,10", header="t_s,slope_deg,v_target_kmh"),
        "t_s",
        "unknown column",
    ),
    "one row": (rows("0,0,10,hard"), "s_m", "a course needs at least 2 rows"),
    "short row": (rows("0,0,10,hard", "5,0,10"), "(rows)", "row 3: 3 values, the header names 4"),
    "not a number": (rows("0,0,10,hard", "5,steep,10,hard"), "slope_deg", "row 3: not a number"),
    "not finite": (rows("0,0,10,hard", "5,0,inf,hard"), "v_target_kmh", "row 3: not a finite"),
    "distance not from 0": (
        rows("1,0,10,hard", "5,0,10,hard"),
        "s_m",
        "row 2: the first distance must be 0",
    ),
    "distance repeated": (
        rows("0,0,10,hard", "5,0,10,hard", "5,0,10,hard"),
        "s_m",
        "row 4: distance must increase strictly",
    ),
    "distance backwards": (
        rows("0,0,10,hard", "# a comment line counts as a line", "5,0,10,hard", "4,0,10,hard"),
        "s_m",
        "row 5: distance must increase strictly",
    ),
    "grade too steep": (
        rows("0,0,10,hard", "5,45.5,10,hard"),
        "slope_deg",
        "row 3: |value| must be <= 45",
    ),
    "grade too steep downhill": (
        rows("0,-46,10,hard", "5,0,10,hard"),
        "slope_deg",
        "row 2: |value| must be <= 45",
    ),
    "speed negative": (
        rows("0,0,10,hard", "5,0,-1,hard"),
        "v_target_kmh",
        "row 3: must be 0 to 150",
    ),
    "speed too high": (
        rows("0,0,151,hard", "5,0,10,hard"),
        "v_target_kmh",
        "row 2: must be 0 to 150",
    ),
    "unknown terrain": (
        rows("0,0,10,hard", "", "5,0,10,mud"),
        "terrain",
        "row 4: unknown terrain 'mud' (known: hard, dry-sand, sandy-loam, clayey-soil, "
        "heavy-clay, snow)",
    ),
    "empty terrain": (rows("0,0,10,hard", "5,0,10,"), "terrain", "row 3: unknown terrain ''"),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_each_broken_rule_names_the_column_and_the_rule(tmp_path: Path, case: str) -> None:
    text, field, rule = BROKEN[case]
    err = reject(tmp_path, text)
    assert err.field == field
    assert err.rule.startswith(rule), err.rule


def test_an_unknown_terrain_lists_the_uploaded_ones_too(tmp_path: Path) -> None:
    err = reject(tmp_path, rows("0,0,10,hard", "5,0,10,mud"), file_terrains=("my-sand",))
    assert err.rule.endswith("heavy-clay, snow, my-sand)")


def test_a_course_parses_from_bytes_with_its_own_source_name() -> None:
    with pytest.raises(InputError, match=r"^upload\.csv: s_m: row 3: distance must increase"):
        parse_course_csv("upload.csv", rows("0,0,10,hard", "0,0,10,hard").encode())


# --- the built-in course ----------------------------------------------------------------------

GRADE_12_PCT_DEG = math.degrees(math.atan(0.12))


def test_sand_hill_is_built_in_and_1_5_km() -> None:
    assert builtin.course_names() == ["sand-hill"]
    course = builtin.load_course("sand-hill")
    assert course.name == "sand-hill"
    assert course.length_m == pytest.approx(1500.0, abs=1.0)
    assert set(course.terrains.values()) == {"hard", "dry-sand", "snow"}


@pytest.mark.parametrize(
    ("s_m", "terrain", "slope_deg", "v_kmh"),
    [
        (100.0, "hard", 0.0, 25.0),  # hard road
        (450.0, "dry-sand", 0.0, 12.0),  # dry sand, level
        (750.0, "dry-sand", GRADE_12_PCT_DEG, 10.0),  # the 12 % sand climb
        (1050.0, "snow", 0.0, 12.0),  # snow
        (1400.0, "hard", 0.0, 25.0),  # back on hard road
    ],
)
def test_sand_hill_has_its_sections(
    s_m: float, terrain: str, slope_deg: float, v_kmh: float
) -> None:
    course = builtin.load_course("sand-hill")
    assert course.terrain_at(s_m) == terrain
    assert course.slope_deg_at(s_m) == pytest.approx(slope_deg, abs=1e-9)
    assert course.v_target_kmh_at(s_m) == pytest.approx(v_kmh)


def test_sand_hill_climbs_on_sand_with_gentle_transitions() -> None:
    course = builtin.load_course("sand-hill")
    s = np.arange(0.0, 1500.5, 1.0)
    slope = course.slope_deg_at(s)
    terrain = course.terrain_code_at(s)
    climbing = slope > 0
    assert set(terrain[climbing].tolist()) == {1}  # dry sand
    assert math.tan(math.radians(slope.max())) == pytest.approx(0.12)
    # no grade step: at most 0.2 deg per metre (12 % ramped in over 40 m)
    assert np.abs(np.diff(slope)).max() <= 0.2
    # the climb: 220 m at 12 % and two 40 m ramps, about 31 m up
    rise_m = np.sum(np.tan(np.radians(slope[:-1] + slope[1:]) / 2.0))
    assert rise_m == pytest.approx(0.12 * 260.0, rel=0.01)
    # nominal duration: 25 km/h on the roads, 10-12 km/h on sand and snow
    assert 360.0 < course.nominal_duration_s() < 400.0


def test_no_such_course() -> None:
    with pytest.raises(InputError, match="no such file and no built-in course \\(built-in: sand"):
        builtin.load_course("moon-hill")
