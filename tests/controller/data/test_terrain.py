"""Terrain JSON and the built-in terrains: TERRAIN.md §3's values, each broken rule named."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from pydantic import ValidationError

from controller.data.errors import InputError
from controller.data.terrain import (
    BUILTIN_TERRAINS,
    FIRST_FILE_TERRAIN_CODE,
    HARD,
    PARAMETERS,
    Terrain,
    list_terrains,
    load_terrain,
    parse_terrain,
    terrain_code,
    terrain_names,
)

# TERRAIN.md §3 (Wong, Table 2.3; K our assumption): n, k_c, k_phi, c, phi, K
TABLE = {
    "dry-sand": (1.1, 0.99, 1528.43, 1.04, 28.0, 0.025),
    "sandy-loam": (0.7, 5.27, 1515.04, 1.72, 29.0, 0.025),
    "clayey-soil": (0.5, 13.19, 692.15, 4.14, 13.0, 0.010),
    "heavy-clay": (0.11, 1.84, 103.27, 20.69, 6.0, 0.010),
    "snow": (1.6, 4.37, 196.72, 1.03, 19.7, 0.040),
}


def base_doc() -> dict[str, Any]:
    """Dry sand as a file terrain of its own name."""
    return dict(zip(("name", *PARAMETERS), ("my-sand", *TABLE["dry-sand"]), strict=True))


def write(tmp_path: Path, doc: Any) -> Path:
    path = tmp_path / "terrain.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def reject(path: Path) -> InputError:
    with pytest.raises(InputError) as info:
        load_terrain(str(path))
    err = info.value
    assert err.source == str(path)
    assert str(err) == f"{err.source}: {err.field}: {err.rule}"
    assert "\n" not in str(err)
    return err


# --- built-in terrains ------------------------------------------------------------------


def test_builtin_names_and_codes() -> None:
    assert terrain_names() == [
        "hard",
        "dry-sand",
        "sandy-loam",
        "clayey-soil",
        "heavy-clay",
        "snow",
    ]
    assert [terrain_code(name) for name in terrain_names()] == [0, 1, 2, 3, 4, 5]
    assert terrain_code("my-sand") is None  # a file terrain: its caller gives it a code
    assert FIRST_FILE_TERRAIN_CODE == 100


@pytest.mark.parametrize("name", list(TABLE))
def test_builtin_terrains_hold_the_table_values(name: str) -> None:
    terrain = load_terrain(name)
    assert terrain is not None and terrain.name == name
    assert tuple(getattr(terrain, f) for f in PARAMETERS) == TABLE[name]
    assert BUILTIN_TERRAINS[name] is terrain


def test_hard_is_no_soil() -> None:
    assert HARD == "hard"
    assert load_terrain("hard") is None


def test_list_terrains_gives_every_builtin_with_its_parameters() -> None:
    listed = list_terrains()
    assert [t["name"] for t in listed] == terrain_names()
    assert [t["code"] for t in listed] == [0, 1, 2, 3, 4, 5]
    keys = {"name", "code", "description", "soft", *PARAMETERS}
    assert all(set(t) == keys for t in listed)
    hard, *soils = listed
    assert hard["soft"] is False and all(hard[f] is None for f in PARAMETERS)
    for t in soils:
        assert t["soft"] is True
        assert tuple(t[f] for f in PARAMETERS) == TABLE[t["name"]]
        assert t["description"]
    json.dumps(listed, allow_nan=False)  # ready for the API


# --- terrain files ----------------------------------------------------------------------


def test_terrain_file_loads(tmp_path: Path) -> None:
    terrain = load_terrain(str(write(tmp_path, base_doc())))
    assert terrain == Terrain(
        name="my-sand", **dict(zip(PARAMETERS, TABLE["dry-sand"], strict=True))
    )


def test_a_file_terrain_round_trips_through_json(tmp_path: Path) -> None:
    terrain = Terrain.model_validate(base_doc())
    again = load_terrain(str(write(tmp_path, json.loads(terrain.model_dump_json()))))
    assert again == terrain
    assert list(json.loads(terrain.model_dump_json())) == ["name", *PARAMETERS]


def test_limits_just_inside_are_accepted(tmp_path: Path) -> None:
    doc = base_doc() | {
        "n": 5,
        "k_c_kn_m_n1": 0,
        "cohesion_kpa": 0,
        "friction_angle_deg": 59.99,
        "shear_modulus_k_m": 1,
    }
    assert load_terrain(str(write(tmp_path, doc))) is not None
    doc = base_doc() | {"k_phi_kn_m_n2": 0, "friction_angle_deg": 0}
    assert load_terrain(str(write(tmp_path, doc))) is not None


@pytest.mark.parametrize("field", ["name", *PARAMETERS])
def test_missing_field_is_named(tmp_path: Path, field: str) -> None:
    doc = base_doc()
    del doc[field]
    err = reject(write(tmp_path, doc))
    assert (err.field, err.rule) == (field, "required field is missing")


def test_unknown_field_is_named(tmp_path: Path) -> None:
    err = reject(write(tmp_path, base_doc() | {"moisture_pct": 15}))
    assert (err.field, err.rule) == ("moisture_pct", "unknown field")


@pytest.mark.parametrize(
    ("field", "value", "rule"),
    [
        ("name", "", "at least 1 character"),
        ("name", "x" * 65, "at most 64 characters"),
        ("n", 0, "greater than 0"),
        ("n", -1.1, "greater than 0"),
        ("n", 5.1, "less than or equal to 5"),
        ("k_c_kn_m_n1", -0.99, "greater than or equal to 0"),
        ("k_phi_kn_m_n2", -1528.43, "greater than or equal to 0"),
        ("cohesion_kpa", -1.04, "greater than or equal to 0"),
        ("friction_angle_deg", -1, "greater than or equal to 0"),
        ("friction_angle_deg", 60, "less than 60"),
        ("shear_modulus_k_m", 0, "greater than 0"),
        ("shear_modulus_k_m", 1.5, "less than or equal to 1"),
        ("n", "soft", "valid number"),
        ("n", float("nan"), "finite"),
        ("k_phi_kn_m_n2", float("inf"), "finite"),
        ("cohesion_kpa", float("-inf"), "finite"),
    ],
)
def test_each_value_rule_is_named(tmp_path: Path, field: str, value: Any, rule: str) -> None:
    err = reject(write(tmp_path, base_doc() | {field: value}))
    assert err.field == field
    assert rule in err.rule


def test_a_soil_that_bears_no_load_is_refused(tmp_path: Path) -> None:
    err = reject(write(tmp_path, base_doc() | {"k_c_kn_m_n1": 0, "k_phi_kn_m_n2": 0}))
    assert err.field == "k_phi_kn_m_n2"
    assert err.rule.startswith("must be > 0 when k_c_kn_m_n1 is 0 (k_c / b + k_phi > 0")


def test_a_soil_that_gives_no_traction_is_refused(tmp_path: Path) -> None:
    err = reject(write(tmp_path, base_doc() | {"cohesion_kpa": 0, "friction_angle_deg": 0}))
    assert err.field == "cohesion_kpa"
    assert err.rule.startswith("must be > 0 when friction_angle_deg is 0 (F_max = b l c")


@pytest.mark.parametrize("name", ["hard", "snow"])
def test_a_file_terrain_may_not_take_a_builtin_name(tmp_path: Path, name: str) -> None:
    err = reject(write(tmp_path, base_doc() | {"name": name}))
    assert err.field == "name"
    assert "built-in terrain" in err.rule


@pytest.mark.parametrize("data", [b"{", b"", b"\xff\xfe"], ids=["truncated", "empty", "bytes"])
def test_invalid_json_is_rejected(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "bad.json"
    path.write_bytes(data)
    err = reject(path)
    assert err.field == "(document)" and err.rule.startswith("not valid JSON")


@pytest.mark.parametrize("doc", [[1, 2], "snow", None])
def test_json_that_is_not_an_object_is_rejected(tmp_path: Path, doc: Any) -> None:
    err = reject(write(tmp_path, doc))
    assert (err.field, err.rule) == ("(document)", "must be a JSON object")


def test_neither_a_file_nor_a_builtin(tmp_path: Path) -> None:
    missing = tmp_path / "nope.json"
    err = reject(missing)
    assert err.field == "(file)"
    assert err.rule == (
        "no such file and no built-in terrain"
        " (built-in: hard, dry-sand, sandy-loam, clayey-soil, heavy-clay, snow)"
    )


def test_builtin_name_wins_over_a_file_of_that_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("snow").write_text("not json", encoding="utf-8")
    assert load_terrain("snow") is BUILTIN_TERRAINS["snow"]


def test_parse_terrain_uses_the_given_source() -> None:
    data = json.dumps(base_doc() | {"n": 0}).encode()
    with pytest.raises(InputError) as info:
        parse_terrain("uploaded terrain", data)
    assert str(info.value) == "uploaded terrain: n: Input should be greater than 0"


def test_terrain_is_frozen() -> None:
    with pytest.raises(ValidationError):
        BUILTIN_TERRAINS["snow"].n = 1.0
