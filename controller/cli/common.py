"""What every ``ddtv`` command shares: the exit statuses, the parser that reports bad input
as an :class:`~controller.data.errors.InputError`, and option parsing helpers."""

from __future__ import annotations

import argparse

from controller.data.errors import InputError

EXIT_OK, EXIT_INPUT, EXIT_UNSTABLE, EXIT_ABORTED, EXIT_UNREACHED, EXIT_CHECK_FAILED = (
    0,
    2,
    3,
    4,
    5,
    6,
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError("command line", self.prog, message)


def _parse_windows(text: str) -> list[tuple[float, float]]:
    windows = []
    for part in text.split(","):
        try:
            a, b = (float(x) for x in part.split("-"))
        except ValueError:
            raise InputError("--windows", part, "each window is START-END in seconds") from None
        if not b > a:
            raise InputError("--windows", part, "END must be after START")
        windows.append((a, b))
    return windows
