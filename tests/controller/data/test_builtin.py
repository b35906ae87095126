"""Built-in profiles, benches and cycles, and name-or-path resolution."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from controller.data.builtin import (
    bench_names,
    cycle_names,
    load_bench,
    load_cycle,
    load_profile,
    profile_names,
)
from controller.data.errors import InputError

PACKAGE = resources.files("controller.data") / "builtin"


def package_bytes(kind: str, filename: str) -> bytes:
    return (PACKAGE / kind / filename).read_bytes()


def test_builtin_names() -> None:
    assert profile_names() == ["20t", "30t"]
    assert bench_names() == ["combined", "paper"]
    assert cycle_names() == ["pivot", "slopes", "straight", "turns"]


@pytest.mark.parametrize("name", ["20t", "30t"])
def test_builtin_profiles_resolve(name: str) -> None:
    p = load_profile(name)
    assert p.name == name
    assert p.mass_kg == {"20t": 20000, "30t": 30000}[name]


@pytest.mark.parametrize("name", ["paper", "combined"])
def test_builtin_benches_resolve(name: str) -> None:
    b = load_bench(name)
    assert b.name == name
    assert b.sample_rate_hz == 500
    assert b.inertia.total_kg_m2 == pytest.approx(541.65)


def test_straight_cycle() -> None:
    c = load_cycle("straight")
    assert c.name == "straight"
    assert c.kind == "target"
    assert c.n_samples == 50001
    assert c.duration_s == pytest.approx(100.0)
    assert c.sample_time_s == pytest.approx(0.002)
    assert c.v_target_kmh is not None
    assert c.v_target_kmh[0] == 0.0  # from rest
    assert c.v_target_kmh.min() >= 0.0
    assert c.v_target_kmh.max() <= 40.0
    np.testing.assert_array_equal(c.slope_deg, 0.0)


def test_slopes_cycle_steps_at_the_reference_times() -> None:
    c = load_cycle("slopes")
    assert c.kind == "target"
    assert c.n_samples == 50001
    assert c.v_target_kmh is not None
    np.testing.assert_array_equal(c.v_target_kmh, 12.0)
    assert c.slope_deg[0] == 4.0
    steps = np.flatnonzero(np.diff(c.slope_deg)) + 1
    np.testing.assert_allclose(c.t_s[steps], [15, 43, 66, 80, 92])
    np.testing.assert_array_equal(c.slope_deg[steps], [8, 12, 15, 18, 20])


@pytest.mark.parametrize("name", ["straight", "slopes"])
def test_builtin_cycle_sha256_is_the_package_file_digest(name: str) -> None:
    data = package_bytes("cycles", f"{name}.csv")
    assert load_cycle(name).sha256 == hashlib.sha256(data).hexdigest()


def test_profile_file_path_works_like_the_name(tmp_path: Path) -> None:
    path = tmp_path / "my30t.json"
    path.write_bytes(package_bytes("profiles", "30t.json"))
    assert load_profile(str(path)) == load_profile("30t")


def test_edited_profile_file_is_read_from_disk(tmp_path: Path) -> None:
    doc = json.loads(package_bytes("profiles", "30t.json"))
    doc["name"], doc["mass_kg"] = "25t", 25000
    path = tmp_path / "25t.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    p = load_profile(str(path))
    assert (p.name, p.mass_kg) == ("25t", 25000)


def test_bench_file_path_works_like_the_name(tmp_path: Path) -> None:
    path = tmp_path / "combined.json"
    path.write_bytes(package_bytes("benches", "combined.json"))
    assert load_bench(str(path)) == load_bench("combined")


def test_cycle_file_path_works_like_the_name(tmp_path: Path) -> None:
    path = tmp_path / "slopes_copy.csv"
    path.write_bytes(package_bytes("cycles", "slopes.csv"))
    by_path = load_cycle(str(path))
    by_name = load_cycle("slopes")
    assert by_path.name == str(path)
    assert by_path.sha256 == by_name.sha256
    assert by_path.v_target_kmh is not None and by_name.v_target_kmh is not None
    np.testing.assert_array_equal(by_path.t_s, by_name.t_s)
    np.testing.assert_array_equal(by_path.slope_deg, by_name.slope_deg)
    np.testing.assert_array_equal(by_path.v_target_kmh, by_name.v_target_kmh)


def test_builtin_name_wins_over_a_file_of_that_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("30t").write_text("not json", encoding="utf-8")
    assert load_profile("30t").mass_kg == 30000


@pytest.mark.parametrize(
    ("loader", "kind", "known"),
    [
        (load_profile, "profile", "20t, 30t"),
        (load_cycle, "cycle", "pivot, slopes, straight, turns"),
    ],
)
def test_unknown_name_is_an_input_error(
    loader: Callable[[str], object], kind: str, known: str
) -> None:
    with pytest.raises(InputError) as info:
        loader("40t")
    err = info.value
    assert err.source == "40t"
    assert err.field == "(file)"
    assert err.rule == f"no such file and no built-in {kind} (built-in: {known})"
    assert str(err) == f"40t: (file): {err.rule}"


def test_unknown_bench_name_is_an_input_error() -> None:
    with pytest.raises(InputError) as info:
        load_bench("lab")
    assert (info.value.source, info.value.field) == ("lab", "(file)")
    assert info.value.rule == "no such file and no built-in bench (built-in: combined, paper)"


def test_missing_file_path_is_an_input_error(tmp_path: Path) -> None:
    path = tmp_path / "nope" / "profile.json"
    with pytest.raises(InputError) as info:
        load_profile(str(path))
    assert (info.value.source, info.value.field) == (str(path), "(file)")


def test_a_directory_is_not_a_file(tmp_path: Path) -> None:
    with pytest.raises(InputError) as info:
        load_cycle(str(tmp_path))
    assert (info.value.source, info.value.field) == (str(tmp_path), "(file)")


def test_builtin_cycle_at_another_bench_rate_is_rejected() -> None:
    with pytest.raises(InputError) as info:
        load_cycle("straight", sample_rate_hz=1000.0)
    assert str(info.value) == "straight: t_s: sample rate is 500 Hz, must be 1000 Hz"


def test_bad_file_keeps_its_path_as_source(tmp_path: Path) -> None:
    path = tmp_path / "b.json"
    path.write_text('{"name": "b", "substeps": 0}', encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_bench(str(path))
    assert (info.value.source, info.value.field) == (str(path), "substeps")


def test_builtin_cycle_cannot_be_corrupted_by_a_caller() -> None:
    # built-in cycles are parsed once per process and shared, so their arrays are read-only
    first = load_cycle("straight")
    assert first.v_target_kmh is not None
    original = float(first.v_target_kmh[1000])
    for array in (first.t_s, first.slope_deg, first.v_target_kmh):
        with pytest.raises(ValueError, match="read-only"):
            array[1000] = 99.0
    again = load_cycle("straight")
    assert again.v_target_kmh is not None
    assert float(again.v_target_kmh[1000]) == original


def test_file_cycles_are_read_only_too(tmp_path: Path) -> None:
    path = tmp_path / "c.csv"
    path.write_text("t_s,slope_deg,T_d_l_Nm,T_d_r_Nm\n0,0,1,2\n0.002,0,3,4\n", encoding="utf-8")
    c = load_cycle(str(path))
    assert c.drive_torque_nm is not None
    with pytest.raises(ValueError, match="read-only"):
        c.drive_torque_nm[0, 0] = 5.0


def test_the_turns_cycle_is_its_generator_written_out() -> None:
    from controller.data.synthetic import turning_cycle

    shipped, built = load_cycle("turns"), turning_cycle()
    assert shipped.curvature_1_m is not None and built.curvature_1_m is not None
    assert shipped.n_samples == built.n_samples == 48001  # 96 s
    np.testing.assert_allclose(shipped.curvature_1_m, built.curvature_1_m, atol=5e-10)
    np.testing.assert_array_equal(shipped.v_target_kmh, built.v_target_kmh)
    # steady left and right turns at 30 m and 15 m radius, then a lane change
    held = np.round(1 / shipped.curvature_1_m[np.abs(shipped.curvature_1_m) > 0.03], 6)
    assert set(np.unique(np.abs(held[np.isin(np.abs(held), (15.0, 30.0))]))) == {15.0, 30.0}


def test_the_pivot_cycle_is_its_generator_written_out() -> None:
    from controller.data.cycle import check_turns
    from controller.data.synthetic import pivot_cycle

    shipped, built = load_cycle("pivot"), pivot_cycle()
    assert shipped.curvature_1_m is not None and built.curvature_1_m is not None
    assert shipped.v_target_kmh is not None and built.v_target_kmh is not None
    assert shipped.n_samples == built.n_samples == 15001  # 30 s
    np.testing.assert_allclose(shipped.curvature_1_m, built.curvature_1_m, atol=5e-10)
    np.testing.assert_allclose(shipped.v_target_kmh, built.v_target_kmh, atol=5e-5)
    # the tightest turn the built-ins allow: |curvature| = 2 / B = 2 / 2.55 m, just inside
    assert np.abs(shipped.curvature_1_m).max() == pytest.approx(2 / 2.55, abs=1e-9)
    check_turns(shipped, 2.55)
    # from standstill: the vehicle is at rest when the curvature is set
    first = int(np.argmax(shipped.curvature_1_m != 0))
    assert shipped.v_target_kmh[first] == 0.0
