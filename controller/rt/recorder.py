"""The run's recorder: the authoritative local run file, written from its own thread.

The control loop hands over blocks of raw rows (every 50 ms); the recorder completes them
(T_ref, mu: ``analysis.load.LoadColumns``), feeds the streaming analysis of the cycle's
samples, appends them to ``run.csv`` (flushed and fsynced at least every second, so a crash
loses at most the last second) and passes them on to the telemetry sink. The queue between
the loop and the recorder is bounded; the loop never waits on the disk or the network.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.analysis.load import LoadColumns, LoadModel
from controller.analysis.summary import RunAnalyser
from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.data.run_terrain import RunTerrains
from controller.data.rundata import FILE_COL, RUN_COLUMNS, RUN_FILE_COLUMNS, analysis_rows
from controller.io.csv_out import RowWriter
from controller.vocabulary import MU_EXCLUSION_NM, RunStateCode

log = logging.getLogger("ddtv.rt")

FloatArray = npt.NDArray[np.float64]

STATE_COL = len(RUN_COLUMNS) + 1
FLUSH_S = 1.0
QUEUE_BLOCKS = 1200  # 60 s of 50 ms blocks


class Recorder(threading.Thread):
    """Writes ``run.csv`` and analyses the run while it goes."""

    def __init__(
        self,
        path: Path,
        profile: VehicleProfile,
        bench: BenchConfig,
        load: LoadModel,
        on_rows: Callable[[FloatArray], None] | None = None,
        terrains: RunTerrains | None = None,
    ) -> None:
        super().__init__(name="recorder", daemon=True)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file = RowWriter(path, RUN_FILE_COLUMNS)
        self._loads = LoadColumns(load, bench.sample_time_s, MU_EXCLUSION_NM, FILE_COL)
        # the analysis covers the cycle's samples only, completed as the batch run is
        self._cycle_loads = LoadColumns(load, bench.sample_time_s, MU_EXCLUSION_NM, FILE_COL)
        self.analyser = RunAnalyser(profile, bench, terrains=terrains)
        self.on_rows = on_rows
        self._queue: queue.Queue[FloatArray | None] = queue.Queue(QUEUE_BLOCKS)
        self.rows_written = 0
        self.cycle_rows = 0
        self._mu_counted = 0
        self._mu_within = 0
        self.error: BaseException | None = None
        self._last_sync = time.monotonic()

    def put(self, block: FloatArray) -> None:
        """Hand over a block of raw rows (blocks only if 60 s are already waiting)."""
        self._queue.put(block)

    def finish(self) -> None:
        """Complete the last row, write everything, close the file."""
        self._queue.put(None)
        self.join(timeout=30)

    def run(self) -> None:
        try:
            while (block := self._queue.get()) is not None:
                self._analyse(
                    self._cycle_loads.push(block[block[:, STATE_COL] == RunStateCode.RUNNING])
                )
                self._write(self._loads.push(block))
            self._analyse(self._cycle_loads.finish())
            self._write(self._loads.finish())
        except BaseException as err:
            log.exception("recorder failed")
            self.error = err
        finally:
            self._file.sync()
            self._file.close()

    def _write(self, rows: FloatArray) -> None:
        if rows.shape[0] == 0:
            return
        self._file.write(rows)
        self.rows_written += rows.shape[0]
        # out of the process before anyone is told of them: rows the server may store (and
        # acknowledge) must survive a crash of this process; fsync (power loss) once a second
        self._file.flush()
        now = time.monotonic()
        if now - self._last_sync >= FLUSH_S:
            self._file.sync()
            self._last_sync = now
        if self.on_rows is not None:
            try:
                self.on_rows(rows)
            except Exception:  # telemetry must never stop the record
                log.exception("telemetry sink failed")

    def _analyse(self, rows: FloatArray) -> None:
        if rows.shape[0]:
            self.analyser.add(analysis_rows(rows))
            self.cycle_rows += rows.shape[0]
            mu = rows[:, FILE_COL["mu_pct"]]
            included = mu[np.isfinite(mu)]
            self._mu_counted += included.size
            self._mu_within += int(np.count_nonzero(np.abs(included) <= 2.0))

    def running_within_2pct(self) -> float | None:
        """Fraction of the cycle's samples so far with raw |mu| <= 2 % (None before any)."""
        return self._mu_within / self._mu_counted if self._mu_counted else None

    def result(self) -> dict[str, Any]:
        return self.analyser.result()
