"""A busy host, made on purpose: takes the loop's CPU away for a while, as a contended
virtual-machine host does (steal time), so that a realtime run on it is stopped by an
overrun burst. For trying the test suite's reruns (``tests/conftest.py``) and the stop path
of an overrun burst by hand; prints when it starts and ends, asserts nothing.

It runs SCHED_FIFO 90 (above the loop's 50) on the last CPU (the loop's), busy for
``--busy-ms`` of every ``--period-ms``, for ``seconds``; needs root or CAP_SYS_NICE.

    .venv/bin/python bench/starve_loop_cpu.py 25 &
    .venv/bin/python -m pytest tests/controller/rt/test_stop_paths.py::test_estop_from_a_signal

(the test's first attempt is stopped by the burst; it is rerun 20 s later and passes)
"""

from __future__ import annotations

import argparse
import os
import sys
import time

PRIORITY = 90
"""Above the loop's SCHED_FIFO priority (50): the loop waits while this one is busy."""


def starve(seconds: float, busy_s: float, period_s: float) -> None:
    """Spin ``busy_s`` of every ``period_s`` on the last CPU for ``seconds``."""
    cpu = sorted(os.sched_getaffinity(0))[-1]
    os.sched_setaffinity(0, {cpu})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PRIORITY))
    print(f"starving CPU {cpu} for {seconds:g} s ({busy_s * 1e3:g} ms of every {period_s * 1e3:g})")
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        started = time.perf_counter()
        while time.perf_counter() - started < busy_s:
            pass
        time.sleep(period_s - busy_s)
    print("done")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("seconds", type=float)
    parser.add_argument("--busy-ms", type=float, default=2.5)
    parser.add_argument("--period-ms", type=float, default=5.0)
    args = parser.parse_args(argv)
    if not 0 < args.busy_ms < args.period_ms:
        parser.error("--busy-ms: must be above 0 and below --period-ms")
    try:
        starve(args.seconds, args.busy_ms / 1e3, args.period_ms / 1e3)
    except PermissionError as err:
        print(f"SCHED_FIFO not permitted: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
