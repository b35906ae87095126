"""A study's variants: each varied parameter's values, combined as a grid or drawn at random.

Pure and deterministic: the same study (seed included) gives the same variants, in the same
order, on every machine (numpy's PCG64 generator, seeded per entry with ``[seed, entry]``,
so adding an entry does not change the draws of the others).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.data.errors import InputError
from controller.studies.model import MAX_VARIANTS, Distribution, Range, Study, Vary


@dataclass(frozen=True)
class Variant:
    """One combination: ``values`` maps each varied path to its value (study order)."""

    index: int
    values: dict[str, Any]


def range_values(r: Range) -> list[Any]:
    """``steps`` evenly spaced values, ``from`` and ``to`` included; integers when both ends
    and the step are whole numbers (a delay in samples stays an integer)."""
    if r.steps == 1:
        return [_plain(r.start)]
    values = np.linspace(r.start, r.stop, r.steps)
    whole = r.start.is_integer() and r.stop.is_integer()
    if whole and (r.stop - r.start) % (r.steps - 1) == 0:
        return [round(float(v)) for v in values]
    return [float(v) for v in values]


def _plain(value: float) -> Any:
    return round(value) if value.is_integer() else value


def _rng(study: Study, entry: int) -> np.random.Generator:
    return np.random.default_rng([study.seed, entry])


def draw(d: Distribution, rng: np.random.Generator, n: int) -> list[float]:
    """``n`` values of the distribution."""
    if d.kind == "normal":
        assert d.mean is not None and d.sd is not None
        return [float(v) for v in rng.normal(d.mean, d.sd, n)]
    assert d.low is not None and d.high is not None
    return [float(v) for v in rng.uniform(d.low, d.high, n)]


def entry_values(study: Study, entry: int) -> list[Any]:
    """The values entry ``entry`` takes in a grid (its list, its range, or its draws)."""
    v: Vary = study.vary[entry]
    if v.values is not None:
        return list(v.values)
    if v.range is not None:
        return range_values(v.range)
    assert v.distribution is not None and v.distribution.samples is not None
    return draw(v.distribution, _rng(study, entry), v.distribution.samples)


def count_variants(study: Study) -> int:
    """How many variants the study has, without building them."""
    if study.mode == "random":
        assert study.samples is not None
        return study.samples
    sizes = []
    for v in study.vary:
        if v.values is not None:
            sizes.append(len(v.values))
        elif v.range is not None:
            sizes.append(v.range.steps)
        else:
            assert v.distribution is not None and v.distribution.samples is not None
            sizes.append(v.distribution.samples)
    return math.prod(sizes)


def expand(study: Study, source: str = "study") -> list[Variant]:
    """Every variant of ``study``: the grid's combinations (the first entry varying slowest)
    or ``samples`` random picks (a distribution draws, a list or range picks one of its
    values, uniformly)."""
    n = count_variants(study)
    if n > MAX_VARIANTS:
        raise InputError(source, "vary", f"{n} variants: at most {MAX_VARIANTS:,} a study")
    paths = [v.path for v in study.vary]
    if study.mode == "grid":
        combos = itertools.product(*(entry_values(study, i) for i in range(len(paths))))
        return [Variant(k, dict(zip(paths, c, strict=True))) for k, c in enumerate(combos)]
    columns: list[list[Any]] = []
    for i, v in enumerate(study.vary):
        rng = _rng(study, i)
        if v.distribution is not None:
            columns.append(draw(v.distribution, rng, n))
        else:
            choices = entry_values(study, i)
            columns.append([choices[int(j)] for j in rng.integers(0, len(choices), n)])
    return [Variant(k, {path: columns[i][k] for i, path in enumerate(paths)}) for k in range(n)]
