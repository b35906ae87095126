"""Built-in profiles, benches, cycles and courses, and name-or-path resolution.

Wherever a profile, bench, cycle or course is named (CLI, worker, API) a built-in name or a file
path works: a name is looked up here first, anything else is read as a file.
"""

from __future__ import annotations

from collections.abc import Collection
from functools import cache
from importlib import resources
from pathlib import Path

from controller.data.bench import BenchConfig
from controller.data.course import Course, parse_course_csv
from controller.data.cycle import Cycle, parse_cycle_csv
from controller.data.cycle import load_cycle as load_cycle_file
from controller.data.errors import InputError
from controller.data.errors import parse_json_model as parse_json_model
from controller.data.profile import VehicleProfile
from controller.vocabulary import SAMPLE_RATE_HZ

_ROOT = resources.files("controller.data") / "builtin"
_KINDS = {"profiles": "profile", "benches": "bench", "cycles": "cycle", "courses": "course"}


def _names(kind: str, suffix: str) -> list[str]:
    return sorted(
        p.name[: -len(suffix)] for p in (_ROOT / kind).iterdir() if p.name.endswith(suffix)
    )


def profile_names() -> list[str]:
    return _names("profiles", ".json")


def bench_names() -> list[str]:
    return _names("benches", ".json")


def cycle_names() -> list[str]:
    return _names("cycles", ".csv")


def course_names() -> list[str]:
    return _names("courses", ".csv")


def _read(kind: str, suffix: str, ref: str) -> tuple[str, bytes]:
    if ref in _names(kind, suffix):
        return ref, (_ROOT / kind / f"{ref}{suffix}").read_bytes()
    path = Path(ref)
    if not path.is_file():
        what = _KINDS[kind]
        known = ", ".join(_names(kind, suffix))
        raise InputError(ref, "(file)", f"no such file and no built-in {what} (built-in: {known})")
    return str(path), path.read_bytes()


def load_profile(ref: str) -> VehicleProfile:
    """A built-in profile name (``20t``, ``30t``) or a profile JSON file."""
    return parse_json_model(*_read("profiles", ".json", ref), VehicleProfile)


def load_bench(ref: str) -> BenchConfig:
    """A built-in bench name (``paper``, ``combined``) or a bench JSON file."""
    return parse_json_model(*_read("benches", ".json", ref), BenchConfig)


@cache
def _builtin_cycle(name: str, sample_rate_hz: float) -> Cycle:
    source, data = _read("cycles", ".csv", name)
    return parse_cycle_csv(source, data, sample_rate_hz)


def load_cycle(ref: str, sample_rate_hz: float = SAMPLE_RATE_HZ) -> Cycle:
    """A built-in cycle name (``straight``, ``slopes``) or a cycle CSV file."""
    if ref in cycle_names():
        return _builtin_cycle(ref, sample_rate_hz)
    path = Path(ref)
    if not path.is_file():
        _read("cycles", ".csv", ref)  # raises the "no such file" error
    return load_cycle_file(path, sample_rate_hz)


def builtin_cycle_csv(name: str) -> bytes:
    """The CSV text of a built-in cycle, as shipped."""
    if name not in cycle_names():
        raise InputError(
            name, "(file)", f"no built-in cycle (built-in: {', '.join(cycle_names())})"
        )
    return _read("cycles", ".csv", name)[1]


def load_course(ref: str, file_terrains: Collection[str] = ()) -> Course:
    """A built-in course name (``sand-hill``) or a course CSV file; ``file_terrains``: the
    names of the terrains uploaded with a course file (a built-in uses built-in terrains)."""
    return parse_course_csv(*_read("courses", ".csv", ref), file_terrains)
