"""Columns of a run's chunks: units from names, and reading a few columns chunk by chunk.

Every writer reads the run through its :data:`~server.reports.record.ChunkSource`; the helpers
here pick columns by name from the run's own stored column list (``runs.columns``), so a
writer never depends on the position of a column in the worker's run file: a run stored
before the vehicle columns (34 columns) and one with them (41) read alike.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from controller.data.rundata import EXTRA_COLUMNS, RUN_COLUMNS, VEHICLE_COLUMNS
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
    ("_m", "m"),
    ("_N", "N"),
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


def export_columns(columns: Sequence[str]) -> tuple[str, ...]:
    """The columns of a run's CSV export (the ``ddtv simulate --out`` format): every
    ``RUN_COLUMNS`` (NaN where the run was recorded without one); then, for a run recorded
    with the vehicle columns, every ``VEHICLE_COLUMNS`` (``SIM_COLUMNS`` in all); then any
    further data column of the run in its stored order. The worker's bookkeeping
    ``EXTRA_COLUMNS`` are left out. A run stored before the vehicle columns (34 columns)
    exports ``RUN_COLUMNS`` as it always did."""
    known = set(RUN_COLUMNS) | set(EXTRA_COLUMNS) | set(VEHICLE_COLUMNS)
    vehicle = VEHICLE_COLUMNS if any(name in columns for name in VEHICLE_COLUMNS) else ()
    return (*RUN_COLUMNS, *vehicle, *(name for name in columns if name not in known))


def iter_columns_filled(
    chunks: ChunkSource, columns: Sequence[str], names: Sequence[str]
) -> Iterator[FloatArray]:
    """:func:`iter_columns`, a name the run has no column of giving NaN (a run recorded
    before the column existed, or a recording's few columns)."""
    present = [name for name in names if name in columns]
    if len(present) == len(names):
        yield from iter_columns(chunks, columns, names)
        return
    at = [names.index(name) for name in present]
    for block in iter_columns(chunks, columns, present):
        full = np.full((block.shape[0], len(names)), np.nan)
        full[:, at] = block
        yield full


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
