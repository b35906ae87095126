"""The study's progress bar on stderr (rich): variants done of all, rate, time left."""

from __future__ import annotations

import time
from types import TracebackType

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


class StudyProgress:
    """``with StudyProgress(total, already) as bar: bar.advance(n)``; the rate counts the
    variants run now (not those a resumed study had stored)."""

    def __init__(self, total: int, already: int = 0, *, enabled: bool = True) -> None:
        self._progress = Progress(
            TextColumn("variants"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[rate]}"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            disable=not enabled,
            transient=False,
        )
        self._task = self._progress.add_task("study", total=total, completed=already, rate="")
        self._t0 = time.perf_counter()
        self._run = 0
        self.total, self.done = total, already

    def __enter__(self) -> StudyProgress:
        self._t0 = time.perf_counter()
        self._progress.start()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        err: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._progress.stop()

    def advance(self, n: int) -> None:
        self._run += n
        self.done += n
        rate = self._run / max(time.perf_counter() - self._t0, 1e-9)
        self._progress.update(self._task, advance=n, rate=f"{rate:.1f} variants/s")
