"""Bench JSON: defaults are the paper's bench, derived gains follow docs/physics.md §8.4, bad
input is one precise InputError."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from controller.data.bench import BenchConfig, Inertia
from controller.data.builtin import load_bench
from controller.data.errors import InputError

J_T = 491.10 + 42.60 + 7.95  # kg m^2, at the drive-wheel shaft (docs/physics.md §1.1)


def write(tmp_path: Path, doc: Any, name: str = "bench.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def reject(path: Path) -> InputError:
    with pytest.raises(InputError) as info:
        load_bench(str(path))
    err = info.value
    assert err.source == str(path)
    assert "\n" not in str(err)
    assert str(err) == f"{err.source}: {err.field}: {err.rule}"
    return err


# --- defaults and derived values ----------------------------------------------------------


def test_bench_inertia_total_is_541_65() -> None:
    assert pytest.approx(541.65) == J_T
    assert Inertia().total_kg_m2 == pytest.approx(541.65, abs=1e-9)
    inertia = Inertia(gearbox_kg_m2=100.0, dynamometer_kg_m2=20.0, shaft_kg_m2=0.0)
    assert inertia.total_kg_m2 == 120.0


def test_default_gains_follow_the_bandwidth_rule() -> None:
    b = BenchConfig(name="defaults")
    assert b.inertia.total_kg_m2 == pytest.approx(541.65)
    assert b.kp_nm_s_rad == pytest.approx(541.65 * 50)
    assert b.kp_nm_s_rad == pytest.approx(27082.5, abs=1e-6)
    assert b.ki_nm_rad == pytest.approx(0.2 * 27082.5 * 50)
    assert b.ki_nm_rad == pytest.approx(270825.0, abs=1e-5)


def test_default_timing() -> None:
    b = BenchConfig(name="defaults")
    assert b.sample_rate_hz == 500.0
    assert b.sample_time_s == pytest.approx(0.002)
    assert b.substeps == 4
    assert b.damping_nm_s_rad == 27.0


def test_builtin_paper_bench_is_the_default_bench() -> None:
    paper = load_bench("paper")
    assert paper.name == "paper"
    assert paper.model_dump(exclude={"name"}) == BenchConfig(name="x").model_dump(exclude={"name"})
    assert paper.kp_nm_s_rad == pytest.approx(27082.5)
    assert paper.ki_nm_rad == pytest.approx(270825.0)


def test_builtin_combined_bench_has_the_reference_non_idealities() -> None:
    b = load_bench("combined")
    assert b.delays.command_samples == 2
    assert b.delays.measurement_samples == 0
    assert b.nonideal.torque_noise_nm == 50
    assert b.nonideal.coulomb_friction_nm == 200
    assert b.nonideal.viscous_friction_nm_s_rad == 10
    assert b.nonideal.true_inertia_factor == 1.05
    # the controller still uses the nominal J_t, so the derived gains are unchanged
    assert b.kp_nm_s_rad == pytest.approx(27082.5)


def test_bandwidth_and_ratio_change_the_derived_gains() -> None:
    b = BenchConfig.model_validate(
        {"name": "b", "gains": {"bandwidth_rad_s": 20, "integral_ratio": 0.5}}
    )
    assert b.kp_nm_s_rad == pytest.approx(541.65 * 20)
    assert b.ki_nm_rad == pytest.approx(0.5 * 541.65 * 20 * 20)


def test_explicit_kp_also_drives_the_derived_ki() -> None:
    b = BenchConfig.model_validate({"name": "b", "gains": {"kp_nm_s_rad": 10000}})
    assert b.kp_nm_s_rad == 10000
    assert b.ki_nm_rad == pytest.approx(0.2 * 10000 * 50)


def test_explicit_ki_wins_and_null_means_derived() -> None:
    b = BenchConfig.model_validate(
        {"name": "b", "gains": {"kp_nm_s_rad": None, "ki_nm_rad": 123.0}}
    )
    assert b.kp_nm_s_rad == pytest.approx(27082.5)
    assert b.ki_nm_rad == 123.0


def test_gains_scale_with_the_bench_inertia() -> None:
    b = BenchConfig.model_validate(
        {"name": "b", "inertia": {"gearbox_kg_m2": 200, "dynamometer_kg_m2": 40, "shaft_kg_m2": 10}}
    )
    assert b.kp_nm_s_rad == pytest.approx(250 * 50)
    assert b.ki_nm_rad == pytest.approx(0.2 * 250 * 50 * 50)


def test_bench_file_loads_by_path(tmp_path: Path) -> None:
    doc = {"name": "mine", "sample_rate_hz": 1000, "nonideal": {"true_inertia_factor": 1.2}}
    b = load_bench(str(write(tmp_path, doc)))
    assert b.name == "mine"
    assert b.sample_time_s == pytest.approx(0.001)
    assert b.nonideal.true_inertia_factor == 1.2
    # everything not given keeps the paper's value
    assert b.inertia == load_bench("paper").inertia


def test_only_the_name_is_required(tmp_path: Path) -> None:
    assert load_bench(str(write(tmp_path, {"name": "n"}))) == BenchConfig(name="n")
    err = reject(write(tmp_path, {}))
    assert err.field == "name"
    assert err.rule == "required field is missing"


# --- rejected values ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("doc", "field", "rule"),
    [
        ({"colour": "red"}, "colour", "unknown field"),
        ({"inertia": {"flywheel_kg_m2": 1}}, "inertia.flywheel_kg_m2", "unknown field"),
        ({"gains": {"kp": 1}}, "gains.kp", "unknown field"),
        ({"inertia": {"gearbox_kg_m2": -491.1}}, "inertia.gearbox_kg_m2", "greater than 0"),
        ({"inertia": {"dynamometer_kg_m2": 0}}, "inertia.dynamometer_kg_m2", "greater than 0"),
        ({"inertia": {"shaft_kg_m2": -1}}, "inertia.shaft_kg_m2", "greater than or equal to 0"),
        ({"damping_nm_s_rad": -27}, "damping_nm_s_rad", "greater than or equal to 0"),
        ({"sample_rate_hz": 0}, "sample_rate_hz", "greater than 0"),
        ({"sample_rate_hz": 50000}, "sample_rate_hz", "less than or equal to 20000"),
        ({"substeps": 0}, "substeps", "greater than or equal to 1"),
        ({"seed": -1}, "seed", "greater than or equal to 0"),
        ({"delays": {"command_samples": 501}}, "delays.command_samples", "less than or equal"),
        ({"delays": {"measurement_samples": -1}}, "delays.measurement_samples", "greater than"),
        ({"gains": {"kp_nm_s_rad": -1}}, "gains.kp_nm_s_rad", "greater than or equal to 0"),
        ({"gains": {"bandwidth_rad_s": 0}}, "gains.bandwidth_rad_s", "greater than 0"),
        (
            {"nonideal": {"true_inertia_factor": 0.1}},
            "nonideal.true_inertia_factor",
            "greater than 0.1",
        ),
        (
            {"nonideal": {"true_inertia_factor": 10}},
            "nonideal.true_inertia_factor",
            "less than 10",
        ),
        (
            {"nonideal": {"encoder_pulses_per_rev": -5}},
            "nonideal.encoder_pulses_per_rev",
            "greater than or equal to 0",
        ),
        (
            {"dynamometer": {"torque_limit_nm": 0}},
            "dynamometer.torque_limit_nm",
            "greater than 0",
        ),
        (
            {"test_object": {"motor_power_limit_w": -1}},
            "test_object.motor_power_limit_w",
            "greater than 0",
        ),
        (
            {"divergence": {"speed_error_rad_s": 0}},
            "divergence.speed_error_rad_s",
            "greater than 0",
        ),
        ({"inertia": 541.65}, "inertia", "valid dictionary"),
        ({"name": ""}, "name", "at least 1 character"),
    ],
)
def test_bad_bench_values_are_named(
    tmp_path: Path, doc: dict[str, Any], field: str, rule: str
) -> None:
    err = reject(write(tmp_path, {"name": "b", **doc}))
    assert err.field == field
    assert rule in err.rule


@pytest.mark.parametrize(
    "field", ["damping_nm_s_rad", "sample_rate_hz", "inertia.gearbox_kg_m2", "gains.kp_nm_s_rad"]
)
def test_nan_values_are_rejected(tmp_path: Path, field: str) -> None:
    doc: dict[str, Any] = {"name": "b"}
    *parent, leaf = field.split(".")
    node = doc
    for p in parent:
        node = node.setdefault(p, {})
    node[leaf] = float("nan")
    err = reject(write(tmp_path, doc))
    assert err.field == field
    assert "finite" in err.rule


@pytest.mark.parametrize("data", [b"", b"{name: paper}", b'{"name": "b"'])
def test_invalid_json_bench_is_rejected(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "bench.json"
    path.write_bytes(data)
    err = reject(path)
    assert err.field == "(document)"
    assert err.rule.startswith("not valid JSON: ")


@pytest.mark.parametrize("doc", [["paper"], "paper", 500])
def test_bench_json_must_be_an_object(tmp_path: Path, doc: Any) -> None:
    err = reject(write(tmp_path, doc))
    assert (err.field, err.rule) == ("(document)", "must be a JSON object")
