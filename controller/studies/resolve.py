"""From a study to the runs of its variants, every one checked before anything runs.

A variant's run is the base's profile and bench JSON with the varied fields set, and the
base's cycle, controller and start speed unless varied: what ``ddtv simulate --profile
P.json --bench B.json --cycle C --controller L [--initial-speed-kmh V]`` takes. A bad path
or value is an ``InputError`` naming the entry (``vary[1] (bench.delays.command_samples)``)
and the value; a value that is only bad with another names the variant.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

from pydantic import BaseModel, ValidationError

from controller.control.records import LAWS
from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_profile
from controller.data.course_run import load_run_ground
from controller.data.errors import InputError, first_problem
from controller.data.profile import VehicleProfile
from controller.studies.expand import Variant, expand
from controller.studies.model import MAX_SPEED_KMH, Study
from controller.studies.paths import RUN_PATHS, check_path, set_path


@dataclasses.dataclass(frozen=True)
class VariantRun:
    """What one variant runs: ``profile`` and ``bench`` are their JSON documents."""

    index: int
    values: dict[str, Any]
    profile: dict[str, Any]
    bench: dict[str, Any]
    cycle: str
    terrain: str | None
    controller: str
    initial_speed_kmh: float | None
    cycle_samples: int = 0
    """The cycle's length in samples: what the run costs (the runner's batching)."""


class _Bases:
    """The profile and bench documents by name or path, each file read once."""

    def __init__(self) -> None:
        self.profiles: dict[str, dict[str, Any]] = {}
        self.benches: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {}
        self.cycles: dict[tuple[str, str | None, float, float], int] = {}

    def profile(self, ref: str) -> dict[str, Any]:
        if ref not in self.profiles:
            self.profiles[ref] = load_profile(ref).model_dump(mode="json")
        return self.profiles[ref]

    def bench(self, ref: str) -> tuple[dict[str, Any], dict[str, Any]]:
        """The bench document, and the defaults of its absent sections (``model``: the
        nominal plant values the controller assumes without one)."""
        if ref not in self.benches:
            bench = load_bench(ref)
            model = bench.controller_model().model_dump(mode="json")
            self.benches[ref] = bench.model_dump(mode="json"), {"model": model}
        return self.benches[ref]

    def check_cycle(
        self, ref: str, terrain: str | None, radius_m: float, sample_rate_hz: float
    ) -> int:
        """The cycle's (or course's) length in samples, as ``ddtv simulate --cycle REF
        --terrain TERRAIN`` loads it; an ``InputError`` when it cannot be run."""
        key = (ref, terrain, radius_m, sample_rate_hz)
        if key not in self.cycles:
            cycle, _ = load_run_ground(ref, terrain, radius_m, sample_rate_hz)
            self.cycles[key] = cycle.n_samples
        return self.cycles[key]


def _check_run_value(path: str, value: Any) -> str | None:
    """Why ``value`` cannot be the run setting ``path`` (type and range), or None."""
    if path == "terrain" and value is None:  # hard ground
        return None
    if path == "initial_speed_kmh":
        if value is None:
            return None
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if not (number and abs(value) <= MAX_SPEED_KMH):
            return f"must be a number within +-{MAX_SPEED_KMH:g} km/h"
        return None
    if not isinstance(value, str) or not value:
        return "must be a name or a file path (a string)"
    if path == "controller" and value not in LAWS:
        return f"no such controller (known: {', '.join(LAWS)})"
    return None


def check_entries(study: Study, source: str) -> None:
    """The base and every entry's path and run values (file values are checked by
    :func:`variant_runs`)."""
    base_error = _check_run_value("controller", study.base.controller)
    if base_error:
        raise InputError(source, "base.controller", base_error)
    for i, v in enumerate(study.vary):
        reason = check_path(v.path)
        if reason:
            raise InputError(source, f"vary[{i}] ({v.path})", reason)
        if v.path in RUN_PATHS and v.values is None and v.path != "initial_speed_kmh":
            raise InputError(source, f"vary[{i}] ({v.path})", "give its values: a list of names")
        for value in v.values or ():
            reason = _check_run_value(v.path, value) if v.path in RUN_PATHS else None
            if reason:
                raise InputError(source, f"vary[{i}] ({v.path})", f"value {value!r}: {reason}")


def _build(study: Study, variant: Variant, bases: _Bases) -> VariantRun:
    b = study.base
    run: dict[str, Any] = {
        "profile": b.profile,
        "bench": b.bench,
        "cycle": b.cycle,
        "terrain": b.terrain,
        "controller": b.controller,
        "initial_speed_kmh": b.initial_speed_kmh,
    }
    run.update({p: v for p, v in variant.values.items() if p in RUN_PATHS})
    profile = copy.deepcopy(bases.profile(run["profile"]))
    bench_doc, bench_defaults = bases.bench(run["bench"])
    docs = {"profile": (profile, {}), "bench": (copy.deepcopy(bench_doc), bench_defaults)}
    for path, value in variant.values.items():
        root, _, rest = path.partition(".")
        if rest:
            doc, defaults = docs[root]
            try:
                set_path(doc, rest.split("."), value, defaults)
            except KeyError as missing:
                raise ValueError(f"the base {root} has no section {missing.args[0]}") from None
    speed = run["initial_speed_kmh"]
    return VariantRun(
        index=variant.index,
        values=variant.values,
        profile=profile,
        bench=docs["bench"][0],
        cycle=run["cycle"],
        terrain=run["terrain"],
        controller=run["controller"],
        initial_speed_kmh=None if speed is None else float(speed),
    )


def _validate(run: VariantRun, bases: _Bases) -> int:
    """The variant's cycle length in samples; ``ValueError`` ("field: rule") when its
    files or cycle are bad."""
    checked: dict[str, BaseModel] = {}
    for name, model, doc in (
        ("profile", VehicleProfile, run.profile),
        ("bench", BenchConfig, run.bench),
    ):
        try:
            checked[name] = model.model_validate(doc)
        except ValidationError as err:
            field, rule = first_problem(err, "(document)")
            raise ValueError(f"{name}.{field}: {rule}") from None
    profile, bench = checked["profile"], checked["bench"]
    assert isinstance(profile, VehicleProfile) and isinstance(bench, BenchConfig)
    try:
        return bases.check_cycle(
            run.cycle, run.terrain, profile.drive_wheel_radius_m, bench.sample_rate_hz
        )
    except InputError as err:
        raise ValueError(f"cycle: {err}") from None


def _culprit(study: Study, variant: Variant, bases: _Bases) -> str | None:
    """The entry whose value alone breaks the base, named with its value; None when only
    the combination is bad."""
    for i, v in enumerate(study.vary):
        alone = Variant(variant.index, {v.path: variant.values[v.path]})
        try:
            _validate(_build(study, alone, bases), bases)
        except ValueError:
            return f"vary[{i}] ({v.path})"
    return None


def _check_base(study: Study, bases: _Bases, source: str) -> None:
    b = study.base
    field = "base.profile"
    try:
        bases.profile(b.profile)
        field = "base.bench"
        rate = BenchConfig.model_validate(bases.bench(b.bench)[0]).sample_rate_hz
        field = "base.cycle" if b.terrain is None else "base.terrain"
        radius = VehicleProfile.model_validate(bases.profile(b.profile)).drive_wheel_radius_m
        bases.check_cycle(b.cycle, b.terrain, radius, rate)
    except InputError as err:
        raise InputError(source, field, str(err)) from None


def variant_runs(study: Study, source: str = "study") -> list[VariantRun]:
    """Every variant's run, all checked: the first bad one is an ``InputError``."""
    check_entries(study, source)
    bases = _Bases()
    _check_base(study, bases, source)
    runs = []
    for variant in expand(study, source):
        try:
            run = _build(study, variant, bases)
            run = dataclasses.replace(run, cycle_samples=_validate(run, bases))
        except (ValueError, InputError) as err:
            entry = _culprit(study, variant, bases)
            if entry is not None:
                value = variant.values[entry.split("(", 1)[1].rstrip(")")]
                raise InputError(source, entry, f"value {value!r}: {err}") from None
            combo = ", ".join(f"{p}={v!r}" for p, v in variant.values.items())
            raise InputError(source, f"variant {variant.index} ({combo})", str(err)) from None
        runs.append(run)
    return runs
