"""Vehicle profile JSON: valid documents load, every broken rule is one precise InputError."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from pydantic import ValidationError

from controller.data.builtin import load_profile, parse_json_model
from controller.data.errors import InputError, from_validation_error
from controller.data.profile import RoadWheels, TrackMasses, VehicleProfile


def base_doc() -> dict[str, Any]:
    """The built-in 30 t profile as a fresh JSON-ready dict."""
    return load_profile("30t").model_dump()


def write(tmp_path: Path, doc: Any, name: str = "profile.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def reject(path: Path) -> InputError:
    with pytest.raises(InputError) as info:
        load_profile(str(path))
    err = info.value
    assert err.source == str(path)
    text = str(err)
    assert "\n" not in text
    assert text == f"{err.source}: {err.field}: {err.rule}"
    return err


def edited(change: dict[str, Any]) -> dict[str, Any]:
    """``base_doc`` with dotted keys set (value ``...`` deletes the key)."""
    doc = base_doc()
    for dotted, value in change.items():
        *parents, leaf = dotted.split(".")
        node = doc
        for p in parents:
            node = node[p]
        if value is ...:
            del node[leaf]
        else:
            node[leaf] = value
    return doc


# --- valid documents ----------------------------------------------------------------------


def test_builtin_30t_holds_table1_and_running_gear_values() -> None:
    p = load_profile("30t")
    assert p.name == "30t"
    assert p.mass_kg == 30000
    assert p.drive_wheel_radius_m == 0.286
    assert p.approach_angle_deg == 28.3
    assert p.departure_angle_deg == 30.1
    assert p.track.total_kg == pytest.approx(1500.0)
    assert p.roadwheels.count_per_side == 6
    assert p.roadwheels.inner_radius_m < p.roadwheels.outer_radius_m
    assert p.drag_area_m2 == pytest.approx(1.0 * 4.84)


def test_20t_differs_from_30t_only_in_name_mass_and_track_width() -> None:
    a = load_profile("20t").model_dump()
    b = load_profile("30t").model_dump()
    assert a["mass_kg"] == 20000
    diff = {k for k in a if a[k] != b[k]}
    assert diff == {"name", "mass_kg", "tracks"}
    # the heavier vehicle has wider tracks on the same running gear (TERRAIN.md)
    assert {k for k in a["tracks"] if a["tracks"][k] != b["tracks"][k]} == {"width_m"}


def test_builtin_profiles_steer_as_steering_md_worked_example() -> None:
    for name in ("20t", "30t"):
        st = load_profile(name).steering
        assert st is not None
        assert (st.track_contact_length_m, st.tread_m, st.lateral_resistance_max) == (
            3.6,
            2.55,
            0.7,
        )
        assert st.yaw_inertia_kg_m2 is None  # the documented default


def test_steering_is_optional_and_its_limits_are_accepted(tmp_path: Path) -> None:
    assert load_profile(str(write(tmp_path, edited({"steering": ...})))).steering is None
    p = load_profile(
        str(
            write(
                tmp_path,
                edited({"steering.lateral_resistance_max": 1.5, "steering.yaw_inertia_kg_m2": 7e4}),
            )
        )
    )
    assert p.steering is not None
    assert p.steering.lateral_resistance_max == 1.5 and p.steering.yaw_inertia_kg_m2 == 7e4


def test_builtin_profiles_carry_their_tracks_for_soft_soil() -> None:
    """TERRAIN.md: 20t b 0.45 m, 30t b 0.55 m, both l 3.6 m (the steering's L)."""
    for name, width in (("20t", 0.45), ("30t", 0.55)):
        p = load_profile(name)
        assert p.tracks is not None and p.steering is not None
        assert (p.tracks.width_m, p.tracks.contact_length_m) == (width, 3.6)
        assert p.can_run_on_soil


def test_tracks_are_optional(tmp_path: Path) -> None:
    p = load_profile(str(write(tmp_path, edited({"tracks": ...}))))
    assert p.tracks is None and not p.can_run_on_soil
    assert p.model_dump() == base_doc() | {"tracks": None}


def test_tracks_without_steering_are_accepted(tmp_path: Path) -> None:
    p = load_profile(
        str(write(tmp_path, edited({"steering": ..., "tracks.contact_length_m": 4.2})))
    )
    assert p.tracks is not None and p.tracks.contact_length_m == 4.2


def test_tracks_and_steering_must_agree_on_the_contact_length(tmp_path: Path) -> None:
    err = reject(write(tmp_path, edited({"tracks.contact_length_m": 3.5})))
    assert err.field == "tracks.contact_length_m"
    assert err.rule == (
        "must equal steering.track_contact_length_m (3.5 m given, 3.6 m there):"
        " the same track on the same ground"
    )
    err = reject(write(tmp_path, edited({"steering.track_contact_length_m": 4.0})))
    assert err.field == "tracks.contact_length_m"
    assert "steering.track_contact_length_m (3.6 m given, 4 m there)" in err.rule


def test_steering_without_a_tread_is_named(tmp_path: Path) -> None:
    err = reject(write(tmp_path, edited({"steering.tread_m": ...})))
    assert err.field == "steering.tread_m"


def test_track_total_is_the_sum_of_the_four_runs() -> None:
    t = TrackMasses(front_kg=1.0, upper_kg=2.0, rear_kg=3.5, lower_kg=4.25)
    assert t.total_kg == 10.75


def test_profile_file_loads_like_the_builtin(tmp_path: Path) -> None:
    path = write(tmp_path, base_doc())
    assert load_profile(str(path)) == load_profile("30t")


def test_zero_track_run_mass_and_solid_wheels_are_allowed(tmp_path: Path) -> None:
    doc = edited({"track.lower_kg": 0, "roadwheels.inner_radius_m": 0, "roadwheels.mass_kg": 0})
    p = load_profile(str(write(tmp_path, doc)))
    assert p.track.lower_kg == 0
    assert p.roadwheels.inner_radius_m == 0


def test_angles_just_inside_the_range_are_accepted(tmp_path: Path) -> None:
    doc = edited({"approach_angle_deg": 0.01, "departure_angle_deg": 89.99})
    p = load_profile(str(write(tmp_path, doc)))
    assert (p.approach_angle_deg, p.departure_angle_deg) == (0.01, 89.99)


def test_body_mass_just_above_both_tracks_is_accepted(tmp_path: Path) -> None:
    doc = edited({"mass_kg": 2 * 1500.0 + 0.01})
    assert load_profile(str(write(tmp_path, doc))).mass_kg == pytest.approx(3000.01)


def test_profile_is_frozen() -> None:
    p = load_profile("30t")
    with pytest.raises(ValidationError):
        p.mass_kg = 1.0


# --- missing and unknown fields -------------------------------------------------------------


@pytest.mark.parametrize(
    "field",
    [
        "name",
        "mass_kg",
        "drive_wheel_radius_m",
        "approach_angle_deg",
        "track",
        "roadwheels",
        "track.upper_kg",
        "roadwheels.outer_radius_m",
    ],
)
def test_missing_field_is_named(tmp_path: Path, field: str) -> None:
    err = reject(write(tmp_path, edited({field: ...})))
    assert err.field == field
    assert err.rule == "required field is missing"


@pytest.mark.parametrize(
    "field", ["frontal_area_m2", "drag_coefficient", "air_density_kg_m3", "rolling_resistance"]
)
def test_without_coastdown_coefficients_the_physical_road_load_is_required(
    tmp_path: Path, field: str
) -> None:
    err = reject(write(tmp_path, edited({field: ...})))
    assert err.field == field
    assert err.rule.startswith("required unless road_load gives the coastdown coefficients")


def test_every_missing_physical_road_load_field_is_listed(tmp_path: Path) -> None:
    err = reject(write(tmp_path, edited({"drag_coefficient": ..., "rolling_resistance": ...})))
    assert err.field == "drag_coefficient"
    assert "missing: drag_coefficient, rolling_resistance" in err.rule


def test_with_coastdown_coefficients_the_physical_road_load_may_be_left_out(
    tmp_path: Path,
) -> None:
    """The issue's "instead of the physical parameters": A, B, C alone give the road load."""
    doc = edited(
        {
            "frontal_area_m2": ...,
            "drag_coefficient": ...,
            "air_density_kg_m3": ...,
            "rolling_resistance": ...,
            "road_load": {"a_n": 14715.0, "b_n_s_m": 0.0, "c_n_s2_m2": 2.9524},
        }
    )
    p = load_profile(str(write(tmp_path, doc)))
    assert p.rolling_resistance is None and p.drag_area_m2 is None
    assert p.road_load is not None and p.road_load.a_n == 14715.0


@pytest.mark.parametrize(
    "field", ["colour", "track.middle_kg", "roadwheels.width_m", "tracks.pitch_m"]
)
def test_unknown_field_is_named(tmp_path: Path, field: str) -> None:
    err = reject(write(tmp_path, edited({field: 1})))
    assert err.field == field
    assert err.rule == "unknown field"


# --- value rules ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value", "rule"),
    [
        ("mass_kg", -30000, "greater than 0"),
        ("mass_kg", 0, "greater than 0"),
        ("track.front_kg", -1, "greater than or equal to 0"),
        ("track.upper_kg", -0.5, "greater than or equal to 0"),
        ("track.rear_kg", -144, "greater than or equal to 0"),
        ("track.lower_kg", -472.5, "greater than or equal to 0"),
        ("roadwheels.mass_kg", -110, "greater than or equal to 0"),
    ],
)
def test_negative_masses_are_rejected(tmp_path: Path, field: str, value: float, rule: str) -> None:
    err = reject(write(tmp_path, edited({field: value})))
    assert err.field == field
    assert rule in err.rule


@pytest.mark.parametrize(
    ("field", "value", "rule"),
    [
        ("drive_wheel_radius_m", 0, "greater than 0"),
        ("frontal_area_m2", -1, "greater than 0"),
        ("rolling_resistance", 1.5, "less than or equal to 1"),
        ("wheel_reducer_ratio", 0, "greater than 0"),
        ("name", "", "at least 1 character"),
        ("name", "x" * 65, "at most 64 characters"),
        ("roadwheels.count_per_side", 21, "less than or equal to 20"),
        ("roadwheels.count_per_side", 2.5, "valid integer"),
        ("roadwheels.outer_radius_m", 0, "greater than 0"),
        ("mass_kg", "heavy", "valid number"),
        ("steering.track_contact_length_m", 0, "greater than 0"),
        ("steering.tread_m", -2.55, "greater than 0"),
        ("steering.lateral_resistance_max", 0, "greater than 0"),
        ("steering.lateral_resistance_max", 1.6, "less than or equal to 1.5"),
        ("steering.yaw_inertia_kg_m2", 0, "greater than 0"),
        ("steering.yaw_inertia_kg_m2", -5e4, "greater than 0"),
        ("tracks.width_m", 0, "greater than 0"),
        ("tracks.width_m", 2.5, "less than or equal to 2"),
        ("tracks.contact_length_m", -3.6, "greater than 0"),
        ("tracks.contact_length_m", 11, "less than or equal to 10"),
        ("tracks.width_m", float("nan"), "finite"),
    ],
)
def test_other_value_rules(tmp_path: Path, field: str, value: Any, rule: str) -> None:
    err = reject(write(tmp_path, edited({field: value})))
    assert err.field == field
    assert rule in err.rule


@pytest.mark.parametrize(
    ("field", "literal"),
    [
        ("mass_kg", "NaN"),
        ("mass_kg", "Infinity"),
        ("drag_coefficient", "-Infinity"),
        ("track.upper_kg", "NaN"),
        ("roadwheels.outer_radius_m", "Infinity"),
    ],
)
def test_non_finite_numbers_are_rejected(tmp_path: Path, field: str, literal: str) -> None:
    # Python's json reads these literals, so the model itself must refuse them
    path = write(tmp_path, edited({field: float(literal.replace("Infinity", "inf"))}))
    assert f": {literal}" in path.read_text(encoding="utf-8")
    err = reject(path)
    assert err.field == field
    assert "finite" in err.rule


@pytest.mark.parametrize("inner", [0.33, 0.4])
def test_inner_radius_not_below_outer_is_rejected(tmp_path: Path, inner: float) -> None:
    err = reject(write(tmp_path, edited({"roadwheels.inner_radius_m": inner})))
    assert err.field == "roadwheels.inner_radius_m"
    assert err.rule == "must be smaller than outer_radius_m (r2 < r1)"


@pytest.mark.parametrize("field", ["approach_angle_deg", "departure_angle_deg"])
@pytest.mark.parametrize("value", [0, 90, -5, 120, 1e9])
def test_angles_outside_0_90_are_rejected(tmp_path: Path, field: str, value: float) -> None:
    err = reject(write(tmp_path, edited({field: value})))
    assert err.field == field
    assert err.rule == "angle must be between 0 and 90 degrees (exclusive)"


def test_nan_angle_is_rejected(tmp_path: Path) -> None:
    path = write(tmp_path, edited({"approach_angle_deg": float("nan")}))
    assert '"approach_angle_deg": NaN' in path.read_text(encoding="utf-8")
    err = reject(path)
    assert err.field == "approach_angle_deg"
    assert "between 0 and 90" in err.rule


@pytest.mark.parametrize("mass", [3000.0, 2999.0, 1500.0])
def test_body_mass_must_exceed_both_tracks(tmp_path: Path, mass: float) -> None:
    err = reject(write(tmp_path, edited({"mass_kg": mass})))
    # a rule across fields still names the field it is about
    assert err.field == "mass_kg"
    assert err.rule == "must exceed the mass of both tracks (2 x track total)"


def test_body_mass_rule_uses_the_track_masses_of_the_file(tmp_path: Path) -> None:
    light_tracks = {f"track.{run}_kg": 100.0 for run in ("front", "upper", "rear", "lower")}
    ok = load_profile(str(write(tmp_path, edited({**light_tracks, "mass_kg": 801.0}))))
    assert ok.track.total_kg == 400.0
    err = reject(write(tmp_path, edited({**light_tracks, "mass_kg": 800.0})))
    assert err.field == "mass_kg"


# --- documents that are not a profile at all ---------------------------------------------


@pytest.mark.parametrize(
    "data",
    [b"{", b"", b'{"name": "x",}', b"name: 30t", b"\xff\xfe\x00"],
    ids=["truncated", "empty", "trailing-comma", "yaml", "bad-bytes"],
)
def test_invalid_json_is_rejected(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "bad.json"
    path.write_bytes(data)
    err = reject(path)
    assert err.field == "(document)"
    assert err.rule.startswith("not valid JSON")


@pytest.mark.parametrize("doc", [[1, 2], "30t", 42, None, True])
def test_json_that_is_not_an_object_is_rejected(tmp_path: Path, doc: Any) -> None:
    err = reject(write(tmp_path, doc))
    assert err.field == "(document)"
    assert err.rule == "must be a JSON object"


def test_section_of_the_wrong_type_is_rejected(tmp_path: Path) -> None:
    err = reject(write(tmp_path, edited({"track": [152.3, 731.2]})))
    assert err.field == "track"
    assert "valid dictionary" in err.rule


def test_parse_json_model_uses_the_given_source() -> None:
    data = json.dumps(edited({"mass_kg": -1})).encode()
    with pytest.raises(InputError) as info:
        parse_json_model("uploaded profile", data, VehicleProfile)
    assert str(info.value) == "uploaded profile: mass_kg: Input should be greater than 0"


# --- the error type itself ------------------------------------------------------------------


def test_input_error_is_a_value_error_with_one_line() -> None:
    err = InputError("a.json", "track.front_kg", "must be >= 0")
    assert isinstance(err, ValueError)
    assert (err.source, err.field, err.rule) == ("a.json", "track.front_kg", "must be >= 0")
    assert str(err) == "a.json: track.front_kg: must be >= 0"


def test_from_validation_error_maps_missing_extra_and_custom_rules() -> None:
    with pytest.raises(ValidationError) as missing:
        TrackMasses.model_validate({"front_kg": 1, "upper_kg": 1, "rear_kg": 1})
    assert str(from_validation_error("s", missing.value)) == (
        "s: lower_kg: required field is missing"
    )
    with pytest.raises(ValidationError) as extra:
        TrackMasses.model_validate(
            {"front_kg": 1, "upper_kg": 1, "rear_kg": 1, "lower_kg": 1, "x": 2}
        )
    assert str(from_validation_error("s", extra.value)) == "s: x: unknown field"
    with pytest.raises(ValidationError) as custom:
        RoadWheels.model_validate(
            {"count_per_side": 1, "mass_kg": 1, "outer_radius_m": 0.2, "inner_radius_m": 0.3}
        )
    err = from_validation_error("s", custom.value)
    # the custom message comes through without pydantic's "Value error, " prefix, and a
    # model-level rule written "field: rule" names that field
    assert (err.field, err.rule) == (
        "inner_radius_m",
        "must be smaller than outer_radius_m (r2 < r1)",
    )


def test_every_builtin_profile_round_trips_through_json(tmp_path: Path) -> None:
    for name in ("20t", "30t"):
        p = load_profile(name)
        path = write(tmp_path, json.loads(p.model_dump_json()), f"{name}.json")
        again = load_profile(str(path))
        assert again == p
        assert math.isclose(again.track.total_kg, 1500.0)
