"""The study file (YAML or JSON): a base run and the parameters to vary (docs/studies.md).

::

    name: mass-delay-inertia
    base: {profile: 30t, cycle: slopes, bench: combined, controller: speed-tracking}
    mode: grid                      # grid: every combination; random: ``samples`` draws
    seed: 0                         # of the distributions and of the random picks
    vary:
      - path: profile.mass_kg
        values: [20000, 25000, 30000]
      - path: bench.delays.command_samples
        range: {from: 0, to: 4, steps: 5}
      - path: bench.nonideal.true_inertia_factor
        distribution: {kind: normal, mean: 1.0, sd: 0.03, samples: 4}

Pure: text in, a validated :class:`Study` out (or an ``InputError`` naming the entry).
"""

from __future__ import annotations

import json
import math
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from controller.data.errors import InputError, first_problem
from controller.vocabulary import ControlLaw

Finite = Annotated[float, Field(allow_inf_nan=False)]
MAX_VARIANTS = 1_000_000
"""More variants than this is a typo, not a study."""
MAX_SPEED_KMH = 150.0
"""``initial_speed_kmh`` within +-this, as ``ddtv simulate --initial-speed-kmh``."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Base(_Strict):
    """The run every variant starts from: what ``ddtv simulate`` takes."""

    profile: Annotated[str, Field(min_length=1)]
    cycle: Annotated[str, Field(min_length=1)]
    bench: Annotated[str, Field(min_length=1)] = "paper"
    controller: str = ControlLaw.SPEED_TRACKING
    initial_speed_kmh: Annotated[float, Field(ge=-MAX_SPEED_KMH, le=MAX_SPEED_KMH)] | None = None
    terrain: Annotated[str, Field(min_length=1)] | None = None
    """As ``ddtv simulate --terrain``: a built-in terrain or a terrain JSON file (None:
    hard; a course names its own)."""


class Range(_Strict):
    """``steps`` evenly spaced values from ``from`` to ``to``, both included."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    start: Annotated[Finite, Field(alias="from")]
    stop: Annotated[Finite, Field(alias="to")]
    steps: Annotated[int, Field(ge=1, le=100_000)]


class Distribution(_Strict):
    """Random values: ``normal`` (``mean``, ``sd``) or ``uniform`` (``low``, ``high``).

    ``samples`` draws in grid mode; in random mode each variant draws its own value."""

    kind: Literal["normal", "uniform"]
    mean: Finite | None = None
    sd: Annotated[float, Field(ge=0, allow_inf_nan=False)] | None = None
    low: Finite | None = None
    high: Finite | None = None
    samples: Annotated[int, Field(ge=1, le=100_000)] | None = None

    @model_validator(mode="after")
    def _parameters(self) -> Distribution:
        for kind, names in (("normal", ("mean", "sd")), ("uniform", ("low", "high"))):
            for name in names:
                given = getattr(self, name) is not None
                if kind == self.kind and not given:
                    raise ValueError(f"{name}: required by a {self.kind} distribution")
                if kind != self.kind and given:
                    raise ValueError(f"{name}: not a parameter of a {self.kind} distribution")
        if self.low is not None and self.high is not None and self.high < self.low:
            raise ValueError("high: must not be below low")
        return self


class Vary(_Strict):
    """One varied parameter: a dotted path and exactly one of values, range, distribution."""

    path: Annotated[str, Field(min_length=1, max_length=200)]
    values: Annotated[list[Any], Field(min_length=1, max_length=100_000)] | None = None
    range: Range | None = None
    distribution: Distribution | None = None

    @model_validator(mode="after")
    def _one_source(self) -> Vary:
        given = [n for n in ("values", "range", "distribution") if getattr(self, n) is not None]
        if len(given) != 1:
            raise ValueError("values: give exactly one of values, range, distribution")
        for value in self.values or ():
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError("values: every value must be finite")
            if value is not None and not isinstance(value, str | int | float | bool):
                raise ValueError("values: each value is a number, a string, a boolean or null")
        return self


class Study(_Strict):
    """A study: the base, the varied parameters and how they combine."""

    name: Annotated[str, Field(min_length=1, max_length=100)] = "study"
    base: Base
    vary: Annotated[list[Vary], Field(min_length=1, max_length=32)]
    mode: Literal["grid", "random"] = "grid"
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 0
    samples: Annotated[int, Field(ge=1, le=MAX_VARIANTS)] | None = None
    """Random mode: how many variants."""

    @model_validator(mode="after")
    def _mode(self) -> Study:
        paths = [v.path for v in self.vary]
        for i, path in enumerate(paths):
            if path in paths[:i]:
                raise ValueError(f"vary: {path} is varied twice")
        if self.mode == "random" and self.samples is None:
            raise ValueError("samples: required in random mode (the number of variants)")
        if self.mode == "grid" and self.samples is not None:
            raise ValueError("samples: random mode only (a grid has every combination)")
        for i, v in enumerate(self.vary):
            d = v.distribution
            if d is not None and self.mode == "grid" and d.samples is None:
                raise ValueError(f"vary.{i}.distribution.samples: required in grid mode")
            if d is not None and self.mode == "random" and d.samples is not None:
                raise ValueError(
                    f"vary.{i}.distribution.samples: random mode draws one value a variant"
                    " (the study's samples)"
                )
        return self


def _document(source: str, text: bytes) -> Any:
    try:
        if source.lower().endswith(".json"):
            return json.loads(text)
        return yaml.safe_load(text)
    except (json.JSONDecodeError, UnicodeDecodeError, yaml.YAMLError) as exc:
        kind = "JSON" if source.lower().endswith(".json") else "YAML"
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(source, "(document)", f"not valid {kind}: {first}") from None


def parse_study(source: str, text: bytes) -> Study:
    """The study in ``text`` (JSON when ``source`` ends in .json, else YAML)."""
    return study_from_document(source, _document(source, text))


def study_from_document(source: str, doc: Any) -> Study:
    """A study from an already parsed document (the server's JSON body)."""
    if not isinstance(doc, dict):
        raise InputError(source, "(document)", "must be a mapping (an object)")
    try:
        return Study.model_validate(doc)
    except ValidationError as exc:
        field, rule = first_problem(exc, "(document)")
        name, sep, rest = rule.partition(": ")
        if sep and field == "(document)":
            field, rule = name, rest
        elif sep and all(p.isidentifier() or p.isdigit() for p in name.split(".")):
            field, rule = (name if name.startswith("vary") else f"{field}.{name}"), rest
        raise InputError(source, _entry_name(doc, field), rule) from None


def _entry_name(doc: dict[str, Any], field: str) -> str:
    """``vary.2.range.steps`` -> ``vary[2] (bench.delays.command_samples): range.steps``."""
    parts = field.split(".")
    if len(parts) >= 2 and parts[0] == "vary" and parts[1].isdigit():
        i = int(parts[1])
        entries = doc.get("vary")
        path = ""
        if isinstance(entries, list) and i < len(entries) and isinstance(entries[i], dict):
            path = f" ({entries[i].get('path')})" if entries[i].get("path") else ""
        rest = ".".join(parts[2:])
        return f"vary[{i}]{path}" + (f": {rest}" if rest else "")
    return field


def study_document(study: Study) -> dict[str, Any]:
    """The study as a JSON document (``study.json``), in the file's own spelling."""
    return study.model_dump(mode="json", by_alias=True, exclude_none=True)
