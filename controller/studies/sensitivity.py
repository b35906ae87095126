"""Which varied parameter moves a result most: main effects over a study's rows (pure).

The main effect of a parameter on a metric is the spread (max - min) of the metric's mean
over the parameter's levels, the other parameters averaged out: a grid's levels are its
values; a parameter with more than :data:`MAX_LEVELS` distinct values (random mode) is cut
into that many equal-count bins, each labelled by its mean value. Rows whose metric is
missing (an error) or not finite are left out. Beside it, Spearman's rank correlation for
numeric parameters (a monotonic trend, sign included).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

MAX_LEVELS = 8

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Levels:
    """A parameter's levels: a label each, and each row's level (-1: left out)."""

    labels: list[Any]
    of_row: npt.NDArray[np.int64]


@dataclass(frozen=True)
class Effect:
    """The main effect of one parameter on one metric."""

    path: str
    spread: float
    """max - min of the level means (the metric's unit); NaN with fewer than 2 levels."""
    levels: list[Any]
    means: list[float]
    counts: list[int]
    spearman: float | None
    """Rank correlation of parameter and metric; None for a non-numeric parameter."""


def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def levels(values: Sequence[Any]) -> Levels:
    """The levels of a parameter's column (a level per distinct value, or binned)."""
    n = len(values)
    distinct = sorted(set(values), key=lambda v: (str(type(v)), v))
    if not _numeric(values) or len(distinct) <= MAX_LEVELS:
        index = {v: i for i, v in enumerate(distinct)}
        return Levels(distinct, np.array([index[v] for v in values], dtype=np.int64))
    x = np.asarray(values, dtype=float)
    order = np.argsort(x, kind="stable")
    of_row = np.empty(n, dtype=np.int64)
    of_row[order] = (np.arange(n) * MAX_LEVELS) // n
    labels = [float(x[of_row == b].mean()) for b in range(MAX_LEVELS)]
    return Levels(labels, of_row)


def _ranks(x: FloatArray) -> FloatArray:
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(len(x), dtype=float)
    for value in np.unique(x):  # ties share their mean rank
        tied = x == value
        ranks[tied] = ranks[tied].mean()
    return ranks


def spearman(x: FloatArray, y: FloatArray) -> float | None:
    """Spearman's rho of ``x`` and ``y`` (None when either is constant or too short)."""
    if len(x) < 3:
        return None
    rx, ry = _ranks(x), _ranks(y)
    sx, sy = rx.std(), ry.std()
    if sx == 0 or sy == 0:
        return None
    return float(((rx - rx.mean()) * (ry - ry.mean())).mean() / (sx * sy))


def main_effect(path: str, values: Sequence[Any], metric: Sequence[float | None]) -> Effect:
    """The main effect of the parameter ``path`` (its column ``values``) on ``metric``."""
    y = np.array([math.nan if m is None else m for m in metric], dtype=float)
    keep = np.isfinite(y)
    kept = [v for v, k in zip(values, keep, strict=True) if k]
    lv = levels(kept)
    yk = y[keep]
    means, counts, labels = [], [], []
    for i, label in enumerate(lv.labels):
        mask = lv.of_row == i
        if mask.any():
            labels.append(label)
            means.append(float(yk[mask].mean()))
            counts.append(int(mask.sum()))
    spread = max(means) - min(means) if len(means) >= 2 else math.nan
    rho = spearman(np.asarray(kept, dtype=float), yk) if kept and _numeric(kept) else None
    return Effect(path, spread, labels, means, counts, rho)


def ranking(columns: dict[str, Sequence[Any]], metric: Sequence[float | None]) -> list[Effect]:
    """Every parameter's main effect, largest spread first (NaN last)."""
    effects = [main_effect(path, values, metric) for path, values in columns.items()]
    return sorted(effects, key=lambda e: (math.isnan(e.spread), -np.nan_to_num(e.spread)))


def heat_map(
    x_values: Sequence[Any], y_values: Sequence[Any], metric: Sequence[float | None]
) -> tuple[list[Any], list[Any], list[list[float | None]]]:
    """The metric's mean over two parameters' levels: (x labels, y labels, rows of the
    matrix by y level, None where no row falls)."""
    z = np.array([math.nan if m is None else m for m in metric], dtype=float)
    keep = np.isfinite(z)
    xs = [v for v, k in zip(x_values, keep, strict=True) if k]
    ys = [v for v, k in zip(y_values, keep, strict=True) if k]
    lx, ly = levels(xs), levels(ys)
    zk = z[keep]
    matrix: list[list[float | None]] = []
    for j in range(len(ly.labels)):
        row: list[float | None] = []
        for i in range(len(lx.labels)):
            mask = (lx.of_row == i) & (ly.of_row == j)
            row.append(float(zk[mask].mean()) if mask.any() else None)
        matrix.append(row)
    return lx.labels, ly.labels, matrix
