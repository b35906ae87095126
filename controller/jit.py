"""One typed wrapper around numba's ``njit``.

The per-sample code (plant, sensors, control laws) is compiled with numba so that the batch
simulator runs the *same* step function as the real-time worker, at thousands of times real
time. ``jit`` keeps mypy's view of the decorated function intact and enables numba's on-disk
cache, so only the first process on a machine pays the compile time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def jit(fn: F) -> F:
    """Compile ``fn`` in nopython mode with caching; the Python original stays at ``.py_func``."""
    return cast(F, numba.njit(cache=True, fastmath=False)(fn))
