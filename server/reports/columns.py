"""Columns of a run's chunks: units from names, and reading a few columns chunk by chunk.

Every writer reads the run through its :data:`~server.reports.record.ChunkSource`; the helpers
here pick columns by name, so a writer never depends on the position of a column in the
worker's run file.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from server.reports.record import ChunkSource, FloatArray

# Longest suffix first: "_rad_s" must win over "_s".
UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_rad_s", "rad/s"),
    ("_kmh", "km/h"),
    ("_deg", "deg"),
    ("_pct", "%"),
    ("_Nm", "Nm"),
    ("_1_m", "1/m"),
    ("_s", "s"),
)


def unit_of(name: str) -> str:
    """The unit a column name carries in its suffix (``omega_act_l_rad_s`` -> ``rad/s``).

    Names without a unit suffix (``k``, ``run_state``, ``drive_status_l``) are unitless: ``""``.
    """
    for suffix, unit in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ""


def column_indices(columns: Sequence[str], names: Sequence[str]) -> list[int]:
    """Positions of ``names`` in ``columns``; a missing name is a ValueError naming it."""
    where = {name: i for i, name in enumerate(columns)}
    missing = [name for name in names if name not in where]
    if missing:
        raise ValueError(f"the run's data has no column {', '.join(missing)}")
    return [where[name] for name in names]


def iter_columns(
    chunks: ChunkSource, columns: Sequence[str], names: Sequence[str]
) -> Iterator[FloatArray]:
    """One pass over the run: blocks of shape ``(n, len(names))``, the named columns in order.

    Empty blocks are skipped, so a consumer never has to handle ``n == 0``.
    """
    idx = column_indices(columns, names)
    for block in chunks():
        if block.shape[0]:
            yield np.asarray(block[:, idx], dtype=np.float64)


def read_columns(
    chunks: ChunkSource, columns: Sequence[str], names: Sequence[str]
) -> dict[str, FloatArray]:
    """The named columns of the whole run, each one contiguous array (one pass).

    Only the named columns are kept, and each is joined on its own, so the transient peak
    is the columns' size plus one column, not twice the columns.
    """
    parts: list[list[FloatArray]] = [[] for _ in names]
    for block in iter_columns(chunks, columns, names):
        for j, part in enumerate(parts):
            part.append(np.ascontiguousarray(block[:, j]))
    out: dict[str, FloatArray] = {}
    for name, part in zip(names, parts, strict=True):
        out[name] = np.concatenate(part) if part else np.zeros(0)
        part.clear()
    return out
