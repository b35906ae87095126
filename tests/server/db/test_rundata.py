"""The run-data chunk codec is lossless, and stored runs read back in order."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from server.db.base import transaction
from server.db.rundata import ChunkFormatError, decode_chunk, encode_chunk
from server.db.runstore import iter_rows, read_rows, store_chunk
from tests.server.conftest import Api


@settings(max_examples=200, deadline=None)
@given(
    hnp.arrays(
        np.float64,
        st.tuples(st.integers(0, 60), st.integers(1, 30)),
        elements=st.floats(allow_nan=True, allow_infinity=True, width=64),
    )
)
def test_chunks_round_trip_bit_for_bit(rows: np.ndarray) -> None:
    back = decode_chunk(encode_chunk(rows))
    assert back.shape == rows.shape
    assert np.array_equal(back.view(np.uint64), rows.view(np.uint64))


def test_smooth_signals_compress() -> None:
    t = np.arange(5000) * 0.002
    rows = np.column_stack([t, np.sin(t), np.round(np.cos(t) * 1e4, 3), np.zeros_like(t)])
    assert len(encode_chunk(rows)) < rows.nbytes / 2


def test_corrupt_chunks_are_refused() -> None:
    data = encode_chunk(np.ones((10, 3)))
    with pytest.raises(ChunkFormatError):
        decode_chunk(b"XXXX" + data[4:])
    with pytest.raises(ChunkFormatError):
        decode_chunk(data[:-5])
    with pytest.raises(ChunkFormatError):
        decode_chunk(b"DD")


def test_store_and_read_back_in_sample_order(api: Api) -> None:
    """Chunks stored with their seqs read back as one run, k ranges cut exactly."""
    r = api.post("/api/benches", role="admin", json={"name": "b"})
    assert r.status_code == 201
    run_id = api.post("/api/runs", json={"profile": "20t", "cycle": "straight"}).json()["id"]
    rng = np.random.default_rng(1)
    full = np.column_stack([np.arange(2500.0), rng.normal(size=(2500, 3))])
    cols = ["k", "a", "b", "c"]
    with transaction(api.ctx.sessions) as db:
        store_chunk(db, run_id, 0, 4, 0, full[:1000], cols)
        store_chunk(db, run_id, 5, 9, 1000, full[1000:2000], cols)
        store_chunk(db, run_id, 10, 10, 2000, full[2000:], cols)
    with pytest.raises(ValueError, match="starts at seq 5"), transaction(api.ctx.sessions) as db:
        store_chunk(db, run_id, 5, 6, 2500, full[:10], cols)
    np.testing.assert_array_equal(read_rows(api.ctx.sessions, run_id, 4), full)
    part = np.vstack(list(iter_rows(api.ctx.sessions, run_id, 990, 2010)))
    np.testing.assert_array_equal(part[:, 0], np.arange(990.0, 2010.0))
    got = api.get(f"/api/runs/{run_id}").json()
    assert got["stored_rows"] == 2500
