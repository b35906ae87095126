"""The study file and its variants: grid, range and random expansion (pure, no cluster)."""

from __future__ import annotations

from typing import Any

import pytest

from controller.data.errors import InputError
from controller.studies.expand import count_variants, expand, range_values
from controller.studies.model import Range, Study, parse_study, study_from_document
from controller.studies.resolve import variant_runs

BASE = {"profile": "20t", "cycle": "straight", "bench": "paper"}


def study(vary: list[dict[str, Any]], **extra: Any) -> Study:
    return study_from_document("s.yaml", {"base": BASE, "vary": vary, **extra})


def test_grid_is_every_combination_first_entry_slowest() -> None:
    s = study(
        [
            {"path": "profile.mass_kg", "values": [18000, 20000]},
            {"path": "bench.delays.command_samples", "range": {"from": 0, "to": 4, "steps": 3}},
        ]
    )
    variants = expand(s)
    assert count_variants(s) == 6
    assert [v.index for v in variants] == list(range(6))
    assert [tuple(v.values.values()) for v in variants] == [
        (18000, 0),
        (18000, 2),
        (18000, 4),
        (20000, 0),
        (20000, 2),
        (20000, 4),
    ]


def test_range_ends_included_integers_when_whole() -> None:
    assert range_values(Range.model_validate({"from": 0, "to": 4, "steps": 5})) == [0, 1, 2, 3, 4]
    assert range_values(Range.model_validate({"from": 0, "to": 1, "steps": 3})) == [0.0, 0.5, 1.0]
    assert range_values(Range.model_validate({"from": 2.5, "to": 9, "steps": 1})) == [2.5]


def test_random_mode_is_seeded_and_reproducible() -> None:
    vary: list[dict[str, Any]] = [
        {
            "path": "bench.nonideal.true_inertia_factor",
            "distribution": {"kind": "normal", "mean": 1.0, "sd": 0.05},
        },
        {"path": "profile.mass_kg", "distribution": {"kind": "uniform", "low": 18e3, "high": 22e3}},
        {"path": "controller", "values": ["speed-tracking", "imd"]},
    ]
    a = expand(study(vary, mode="random", samples=50, seed=7))
    b = expand(study(vary, mode="random", samples=50, seed=7))
    c = expand(study(vary, mode="random", samples=50, seed=8))
    assert a == b and a != c and len(a) == 50
    masses = [v.values["profile.mass_kg"] for v in a]
    assert all(18e3 <= m <= 22e3 for m in masses) and len(set(masses)) == 50
    assert {v.values["controller"] for v in a} == {"speed-tracking", "imd"}
    # an entry's draws do not depend on the entries after it
    d = expand(study(vary[:1], mode="random", samples=50, seed=7))
    assert [v.values[vary[0]["path"]] for v in d] == [v.values[vary[0]["path"]] for v in a]


def test_grid_distribution_draws_its_samples() -> None:
    s = study(
        [
            {
                "path": "profile.mass_kg",
                "distribution": {"kind": "normal", "mean": 2e4, "sd": 500, "samples": 4},
            }
        ]
    )
    assert len({v.values["profile.mass_kg"] for v in expand(s)}) == 4


def test_yaml_and_json_spell_the_same_study() -> None:
    yaml_text = (
        b"base: {profile: 20t, cycle: straight}\n"
        b"vary:\n  - {path: cycle, values: [straight, slopes]}\n"
    )
    json_text = (
        b'{"base": {"profile": "20t", "cycle": "straight"},'
        b' "vary": [{"path": "cycle", "values": ["straight", "slopes"]}]}'
    )
    assert parse_study("s.yaml", yaml_text) == parse_study("s.json", json_text)


def test_variant_runs_set_the_paths_and_fill_the_bench_model() -> None:
    s = study(
        [
            {"path": "bench.model.left.inertia_kg_m2", "values": [500.0]},
            {"path": "profile.mass_kg", "values": [19000]},
            {"path": "initial_speed_kmh", "values": [10]},
        ]
    )
    (run,) = variant_runs(s)
    assert run.profile["mass_kg"] == 19000
    assert run.bench["model"]["left"]["inertia_kg_m2"] == 500.0
    assert run.bench["model"]["right"]["inertia_kg_m2"] == pytest.approx(541.65)
    assert run.initial_speed_kmh == 10.0 and run.cycle == "straight"
    assert run.cycle_samples == 50001


@pytest.mark.parametrize(
    ("vary", "extra", "entry", "words"),
    [
        ([{"path": "profile.mass", "values": [1]}], {}, "vary[0] (profile.mass)", "no field mass"),
        ([{"path": "bench.delays", "values": [1]}], {}, "vary[0] (bench.delays)", "a section"),
        ([{"path": "speed", "values": [1]}], {}, "vary[0] (speed)", "path must be one of"),
        (
            [{"path": "profile.mass_kg", "values": [2e4, -5]}],
            {},
            "vary[0] (profile.mass_kg)",
            "value -5",
        ),
        (
            [{"path": "bench.delays.command_samples", "values": [0.5]}],
            {},
            "vary[0] (bench.delays.command_samples)",
            "value 0.5",
        ),
        (
            [{"path": "controller", "values": ["pid2"]}],
            {},
            "vary[0] (controller)",
            "no such controller",
        ),
        ([{"path": "cycle", "values": ["nowhere.csv"]}], {}, "vary[0] (cycle)", "no such file"),
        (
            [{"path": "profile.mass_kg", "range": {"from": 1, "to": 2, "steps": 0}}],
            {},
            "vary[0] (profile.mass_kg): range.steps",
            "greater than or equal to 1",
        ),
        (
            [{"path": "profile.mass_kg", "values": [1], "range": {"from": 1, "to": 2, "steps": 2}}],
            {},
            "vary[0] (profile.mass_kg)",
            "exactly one of",
        ),
        (
            [{"path": "profile.mass_kg", "distribution": {"kind": "normal", "mean": 1}}],
            {"mode": "random", "samples": 3},
            "vary[0] (profile.mass_kg): distribution",
            "sd",
        ),
        ([{"path": "profile.mass_kg", "values": [1]}], {"mode": "random"}, "samples", "required"),
        (
            [{"path": "profile.road_load.a_n", "values": [2.0]}],
            {},
            "vary[0] (profile.road_load.a_n)",
            "no section road_load",
        ),
    ],
)
def test_bad_entries_name_the_entry(
    vary: list[dict[str, Any]], extra: dict[str, Any], entry: str, words: str
) -> None:
    with pytest.raises(InputError) as err:
        variant_runs(study(vary, **extra), "s.yaml")
    assert err.value.field.startswith(entry) and words in str(err.value), str(err.value)


def test_terrain_as_ddtv_simulate_takes_it() -> None:
    vary = [{"path": "terrain", "values": [None, "snow"]}]
    s = study_from_document("s.yaml", {"base": {**BASE, "terrain": "dry-sand"}, "vary": vary})
    assert [r.terrain for r in variant_runs(s, "s.yaml")] == [None, "snow"]
    bad = study_from_document("s.yaml", {"base": {**BASE, "terrain": "sand"}, "vary": vary})
    with pytest.raises(InputError, match=r"base\.terrain"):
        variant_runs(bad, "s.yaml")


def test_a_bad_combination_names_the_variant() -> None:
    # each mass is fine with the base tracks; 2 x the track total is 3000 kg, so with 1600 kg
    # per track the lighter mass is not
    s = study(
        [
            {"path": "profile.mass_kg", "values": [4000, 30000]},
            {"path": "profile.track.lower_kg", "values": [472.5, 2000]},
        ]
    )
    with pytest.raises(InputError) as err:
        variant_runs(s, "s.yaml")
    assert err.value.field.startswith("variant 1 (profile.mass_kg=4000")


def test_the_pure_parts_import_no_cluster_or_storage() -> None:
    import subprocess
    import sys

    code = (
        "import sys, controller.studies.model, controller.studies.expand,"
        " controller.studies.paths, controller.studies.sensitivity;"
        " print(sorted(m for m in ('distributed', 'dask', 'pyarrow', 'rich') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
