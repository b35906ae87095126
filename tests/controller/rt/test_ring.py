"""The shared-memory rings between the loop's process and the worker."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

from controller.rt.ring import FrameRing, RowRing


def write_rows(path: str, n: int) -> None:
    ring = RowRing.attach(path)
    for k in range(n):
        ring.push(np.array([k, 2.0 * k, -k]))
    ring.close()


def test_rows_cross_processes_in_order() -> None:
    ring = RowRing.create(capacity=10_000, columns=3)
    try:
        child = multiprocessing.get_context("spawn").Process(
            target=write_rows, args=(str(ring.path), 5000)
        )
        child.start()
        child.join(60)
        assert child.exitcode == 0
        rows = ring.take()
        assert rows.shape == (5000, 3)
        np.testing.assert_array_equal(rows[:, 0], np.arange(5000))
        np.testing.assert_array_equal(rows[:, 1], 2.0 * np.arange(5000))
        assert ring.take().shape == (0, 3)
    finally:
        ring.close()
        ring.unlink()


def test_wraps_around_and_takes_in_limited_steps() -> None:
    ring = RowRing.create(capacity=8, columns=2)
    try:
        got = []
        for k in range(30):
            assert ring.push(np.array([k, k]))
            if k % 3 == 2:
                got.append(ring.take(limit=2))
                got.append(ring.take())
        got.append(ring.take())
        rows = np.concatenate(got)
        np.testing.assert_array_equal(rows[:, 0], np.arange(30))
        assert ring.lost == 0
    finally:
        ring.close()
        ring.unlink()


def test_a_full_ring_counts_what_it_could_not_take_and_overwrites_nothing() -> None:
    ring = RowRing.create(capacity=4, columns=1)
    try:
        assert ring.fill() == 0.0
        for k in range(4):
            assert ring.push(np.array([k]))
        assert ring.fill() == 1.0
        assert not ring.push(np.array([99]))
        assert ring.lost == 1
        np.testing.assert_array_equal(ring.take()[:, 0], [0, 1, 2, 3])
    finally:
        ring.close()
        ring.unlink()


def test_bad_sizes_are_refused() -> None:
    with pytest.raises(ValueError, match="capacity"):
        RowRing.create(capacity=1, columns=3)


def test_frames_keep_id_data_direction_and_time() -> None:
    ring = FrameRing.create(capacity=4)
    try:
        ring.push(1.5, [(0x100, b"\x01\x02\x03")], False)
        ring.push(2.5, [(0x7FF, b"12345678")], True)
        assert ring.take() == [
            (1.5, 0x100, b"\x01\x02\x03", False),
            (2.5, 0x7FF, b"12345678", True),
        ]
        ring.push(0.0, [(i, b"") for i in range(6)], True)
        assert ring.lost == 2
        assert [f[1] for f in ring.take()] == [0, 1, 2, 3]
    finally:
        ring.close()
        ring.unlink()
