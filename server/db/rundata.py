"""Full-rate run data in the database: blocks of rows, compressed column by column.

A chunk is ``n`` consecutive rows of ``c`` float64 columns. Encoding: the block is stored
column-major; each value is XORed with the previous value of its column (slowly changing
signals then share their high bytes, which become zeros); the 8 bytes of every value are
split into 8 byte planes (byte shuffle); the result is zlib-compressed (level 1: the
fastest, and here no worse than level 6). Lossless: every float64 reads back bit for bit.

Measured (``make bench``): about 90 bytes per row of the worker's 23 columns, half the
raw 184 bytes; the values carry the 9 significant digits of the worker's ``run.csv`` and
sensor noise, so there is little more to take out without losing precision. A 10-minute
run at 500 Hz (300,000 rows) is about 27 MB in the database.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

MAGIC = b"DDR1"
_HEADER = struct.Struct("<4sIH")  # magic, rows, columns


class ChunkFormatError(ValueError):
    """Bytes that are not a run-data chunk of this format."""


def encode_chunk(rows: FloatArray) -> bytes:
    """``rows`` (n, c) float64 as a compressed chunk."""
    block = np.asarray(rows, dtype=np.float64)
    if block.ndim != 2:
        raise ValueError(f"rows must be 2-D, got {block.ndim}-D")
    n, c = block.shape
    words = np.ascontiguousarray(block.T).view(np.uint64)
    delta = words.copy()
    delta[:, 1:] ^= words[:, :-1]
    planes = delta.view(np.uint8).reshape(-1, 8).T
    return _HEADER.pack(MAGIC, n, c) + zlib.compress(planes.tobytes(), 1)


def decode_chunk(data: bytes) -> FloatArray:
    """The (n, c) float64 rows of a chunk made by :func:`encode_chunk`."""
    if len(data) < _HEADER.size:
        raise ChunkFormatError("chunk too short")
    magic, n, c = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ChunkFormatError(f"not a run-data chunk (magic {magic!r})")
    try:
        body = zlib.decompress(data[_HEADER.size :])
    except zlib.error as err:
        raise ChunkFormatError(f"corrupt chunk: {err}") from None
    if len(body) != 8 * n * c:
        raise ChunkFormatError(f"chunk holds {len(body)} bytes, expected {8 * n * c}")
    planes = np.frombuffer(body, dtype=np.uint8).reshape(8, n * c)
    delta = np.ascontiguousarray(planes.T).view(np.uint64).reshape(c, n)
    words = np.bitwise_xor.accumulate(delta, axis=1)
    return np.ascontiguousarray(words.view(np.float64).T)
