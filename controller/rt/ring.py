"""A bounded shared-memory ring of fixed-width rows, one writer and one reader process.

The 500 Hz loop process writes each tick's row (float64 columns) into the ring; the worker's
other process reads them for the recorder, the analysis and telemetry. The ring is a file
in ``/dev/shm`` (RAM) mapped by both: a header of two counters and ``capacity`` rows.

- ``written`` (header word 0) counts the rows written; only the writer advances it, after
  the row is in place (x86-64 and ARMv8 keep a store after the stores before it for other
  cores when, as here, it is a separate aligned 8-byte store made after them by the same
  thread; a reader that sees the new count sees the row).
- ``read`` (header word 1) counts the rows the reader has taken; only the reader advances it.

The writer never waits. :meth:`RowRing.fill` tells it how full the ring is, so the loop can
stop the run in a controlled way before anything is lost; if the reader is dead and the
ring is full, a row that does not fit is counted in ``lost`` (header word 2), never
overwritten in silence, and the run's record says so.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import secrets
import struct
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

_HEADER_WORDS = 4  # written, read, lost, columns
_W, _R, _LOST, _COLS = 0, 1, 2, 3


def _shm_dir() -> Path:
    shm = Path("/dev/shm")
    return shm if shm.is_dir() and os.access(shm, os.W_OK) else Path(tempfile.gettempdir())


def _map_file(path: Path, size: int | None) -> mmap.mmap:
    """Map ``path``: a new file of ``size`` bytes (only this user may open it), or with
    ``size`` None the one another process made."""
    if size is not None:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
        os.ftruncate(fd, size)
    else:
        fd = os.open(path, os.O_RDWR)
    try:
        return mmap.mmap(fd, os.fstat(fd).st_size)
    finally:
        os.close(fd)


def _new_path(kind: str) -> Path:
    """A fresh file name in shared memory (``/dev/shm``, else the temporary directory)."""
    return _shm_dir() / f"ddtv-{kind}-{os.getpid()}-{secrets.token_hex(6)}"


class _SharedFile:
    """A file in shared memory, mapped; the creator removes it at the end of the run."""

    path: Path
    _map: mmap.mmap

    def close(self) -> None:
        """Unmap (views into the map must be gone first)."""
        with contextlib.suppress(BufferError):
            self._map.close()

    def unlink(self) -> None:
        """Remove the file (the creator, at the end of the run)."""
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


class RowRing(_SharedFile):
    """``capacity`` rows of ``columns`` float64 values in a file mapped into memory."""

    def __init__(self, path: Path, *, create: bool, capacity: int = 0, columns: int = 0) -> None:
        self.path = path
        if create and (capacity < 2 or columns < 1):
            raise ValueError("a ring needs a capacity of 2 rows or more and 1 column or more")
        self._map = _map_file(path, 8 * (_HEADER_WORDS + capacity * columns) if create else None)
        size = len(self._map)
        words = np.frombuffer(self._map, dtype=np.int64, count=_HEADER_WORDS)
        self._header = words
        if create:
            self._header[:] = 0
            self._header[_COLS] = columns
        self.columns = int(self._header[_COLS])
        self.capacity = (size // 8 - _HEADER_WORDS) // self.columns
        self._rows: FloatArray = np.frombuffer(
            self._map, dtype=np.float64, offset=8 * _HEADER_WORDS
        ).reshape(self.capacity, self.columns)

    @classmethod
    def create(cls, capacity: int, columns: int) -> RowRing:
        """A new ring in shared memory (``/dev/shm``, else the temporary directory)."""
        return cls(_new_path("ring"), create=True, capacity=capacity, columns=columns)

    @classmethod
    def attach(cls, path: Path | str) -> RowRing:
        """The ring another process created at ``path``."""
        return cls(Path(path), create=False)

    # --- writer ---------------------------------------------------------------------------

    def fill(self) -> float:
        """Fraction of the ring holding rows not yet read (0 empty, 1 full)."""
        return float(self._header[_W] - self._header[_R]) / self.capacity

    def push(self, row: FloatArray) -> bool:
        """Append one row; False (and counted as lost) when the ring is full."""
        w = int(self._header[_W])
        if w - int(self._header[_R]) >= self.capacity:
            self._header[_LOST] += 1
            return False
        self._rows[w % self.capacity] = row
        self._header[_W] = w + 1
        return True

    # --- reader ---------------------------------------------------------------------------

    @property
    def written(self) -> int:
        return int(self._header[_W])

    @property
    def available(self) -> int:
        """Rows written and not yet taken."""
        return int(self._header[_W] - self._header[_R])

    @property
    def lost(self) -> int:
        """Rows the writer could not put in because the ring was full."""
        return int(self._header[_LOST])

    def take(self, limit: int | None = None) -> FloatArray:
        """The rows written since the last call (a copy, oldest first), at most ``limit``."""
        r = int(self._header[_R])
        w = int(self._header[_W])
        n = w - r if limit is None else min(w - r, limit)
        if n <= 0:
            return np.empty((0, self.columns))
        start = r % self.capacity
        end = start + n
        if end <= self.capacity:
            out = self._rows[start:end].copy()
        else:
            out = np.concatenate([self._rows[start:], self._rows[: end - self.capacity]])
        self._header[_R] = r + n
        return out

    # --- lifetime -------------------------------------------------------------------------

    def close(self) -> None:
        del self._rows, self._header  # the numpy views into the map
        super().close()


_FRAME_RECORD = struct.Struct("<dIBB8s2x")  # timestamp s, id, dlc, received, data: 24 bytes
_FRAME_HEADER = struct.Struct("<qqq")  # written, read, lost


class FrameRing(_SharedFile):
    """A shared-memory ring of CAN frames (24-byte records), for the run's CAN log.

    The loop's process :meth:`push`-es every frame it sends and receives (one ``pack_into``,
    no allocation to speak of); the worker writes the log file from :meth:`take`. A full
    ring drops the frame and counts it in :attr:`lost` (the log says so; the run file, the
    authoritative record, does not depend on it).
    """

    def __init__(self, path: Path, *, create: bool, capacity: int = 0) -> None:
        self.path = path
        size = _FRAME_HEADER.size + capacity * _FRAME_RECORD.size
        self._map = _map_file(path, size if create else None)
        self.capacity = (len(self._map) - _FRAME_HEADER.size) // _FRAME_RECORD.size

    @classmethod
    def create(cls, capacity: int) -> FrameRing:
        return cls(_new_path("frames"), create=True, capacity=capacity)

    @classmethod
    def attach(cls, path: Path | str) -> FrameRing:
        return cls(Path(path), create=False)

    def push(self, timestamp_s: float, frames: Sequence[tuple[int, bytes]], received: bool) -> None:
        """A batch of frames ``(id, data)`` sent or received at ``timestamp_s`` (the writer:
        the loop's process; one header read and write a batch)."""
        w, r, lost = _FRAME_HEADER.unpack_from(self._map, 0)
        room = max(self.capacity - (w - r), 0)
        if room < len(frames):
            struct.pack_into("<q", self._map, 16, lost + len(frames) - room)
            frames = frames[:room]
        size, capacity, pack = _FRAME_RECORD.size, self.capacity, _FRAME_RECORD.pack_into
        for fid, data in frames:
            offset = _FRAME_HEADER.size + (w % capacity) * size
            pack(self._map, offset, timestamp_s, fid, len(data), received, bytes(data))
            w += 1
        struct.pack_into("<q", self._map, 0, w)

    @property
    def lost(self) -> int:
        return int(_FRAME_HEADER.unpack_from(self._map, 0)[2])

    def take(self) -> list[tuple[float, int, bytes, bool]]:
        """Frames pushed since the last call (the reader: the worker)."""
        w, r, _ = _FRAME_HEADER.unpack_from(self._map, 0)
        out = []
        for i in range(r, w):
            offset = _FRAME_HEADER.size + (i % self.capacity) * _FRAME_RECORD.size
            ts, fid, dlc, rx, data = _FRAME_RECORD.unpack_from(self._map, offset)
            out.append((ts, fid, data[:dlc], bool(rx)))
        struct.pack_into("<q", self._map, 8, w)
        return out
