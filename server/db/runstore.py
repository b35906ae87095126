"""Storing and reading a run's full-rate data and events (synchronous; the hub calls these
in worker threads)."""

from __future__ import annotations

from collections.abc import Iterator
from datetime import datetime
from typing import Any

import numpy as np
import numpy.typing as npt
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from server.db.models import Run, RunChunk, RunEvent, utcnow
from server.db.rundata import decode_chunk, encode_chunk

FloatArray = npt.NDArray[np.float64]


def store_chunk(
    db: Session,
    run_id: int,
    seq_first: int,
    seq_last: int,
    k_first: int,
    rows: FloatArray,
    columns: list[str],
) -> None:
    """Store rows of telemetry batches ``seq_first..seq_last`` and advance the run's
    ``stored_seq``; the caller acknowledges ``seq_last`` once this has committed."""
    run = db.get(Run, run_id, with_for_update=True)
    if run is None:
        raise KeyError(run_id)
    if seq_first != run.stored_seq + 1:
        raise ValueError(f"run {run_id}: chunk starts at seq {seq_first}, stored {run.stored_seq}")
    db.add(
        RunChunk(
            run_id=run_id,
            seq_first=seq_first,
            seq_last=seq_last,
            k_first=k_first,
            n_rows=int(rows.shape[0]),
            data=encode_chunk(rows),
        )
    )
    run.stored_seq = seq_last
    run.stored_rows += int(rows.shape[0])
    if run.columns is None:
        run.columns = list(columns)


def add_event(db: Session, run_id: int, kind: str, k: int | None, data: dict[str, Any]) -> None:
    db.add(RunEvent(run_id=run_id, kind=kind, k=k, data=data, at=utcnow()))


def iter_rows(
    sessions: sessionmaker[Session], run_id: int, k_from: int = 0, k_to: int | None = None
) -> Iterator[FloatArray]:
    """The run's rows in sample order, one stored chunk at a time (rows ``k_from`` up to
    but not including ``k_to``). Each chunk is read in its own short session, so a long
    download never holds a transaction open while it streams."""
    with sessions() as db:
        index = db.execute(
            select(RunChunk.id, RunChunk.k_first, RunChunk.n_rows)
            .where(RunChunk.run_id == run_id)
            .order_by(RunChunk.k_first)
        ).all()
    for chunk_id, k_first, n_rows in index:
        if k_first + n_rows <= k_from or (k_to is not None and k_first >= k_to):
            continue
        with sessions() as db:
            data = db.scalar(select(RunChunk.data).where(RunChunk.id == chunk_id))
        if data is None:
            continue
        rows = decode_chunk(data)
        lo = max(0, k_from - k_first)
        hi = n_rows if k_to is None else min(n_rows, k_to - k_first)
        yield rows[lo:hi]


def read_rows(sessions: sessionmaker[Session], run_id: int, n_columns: int) -> FloatArray:
    """All of the run's rows as one array (for a run of bounded length)."""
    blocks = list(iter_rows(sessions, run_id))
    if not blocks:
        return np.empty((0, n_columns))
    return np.vstack(blocks)


def iso(value: datetime | None) -> str | None:
    return value.isoformat() if value is not None else None
