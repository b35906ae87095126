"""Studies on the server: each runs in a thread of its own on the server's cluster setting,
in ``<data dir>/studies/<id>/`` (``results.parquet`` and ``study.json``, as ``ddtv study
run --out`` writes them: the directory is the record, no table is needed).

The cluster: ``DDTV_STUDY_SCHEDULER`` (``tcp://HOST:PORT``), else a local cluster of N-1
worker processes on an N-core server, pinned off the core a local bench's realtime loop
takes (``controller.cpus.loop_cpu``; one core stays for the loop; at least one
worker). docs/studies.md, "On the server".
"""

from __future__ import annotations

import logging
import os
import threading
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from controller.cpus import allowed_cpus, loop_cpu
from controller.studies import store
from controller.studies.model import Study
from controller.studies.resolve import variant_runs
from controller.studies.runner import run_study
from server.schemas.studies import StudyPublic, StudyState

log = logging.getLogger("ddtv.studies")

SCHEDULER_ENV = "DDTV_STUDY_SCHEDULER"
ID_PATTERN = r"^[0-9a-f]{12}$"


def study_scheduler() -> str | None:
    """The cluster setting: a scheduler's address, or None (a local cluster)."""
    value = os.environ.get(SCHEDULER_ENV, "").strip()
    return value or None


def local_worker_cpus() -> list[int] | None:
    """The CPUs of a local cluster's workers: every CPU this server may use but the loop's;
    None (no pinning) on a single CPU or where the platform has no affinity."""
    loop = loop_cpu()
    if loop is None:
        return None
    others = [c for c in allowed_cpus() or [] if c != loop]
    return others or None


def local_workers() -> int:
    """N-1 worker processes on N cores (at least one): one per CPU off the loop's."""
    cpus = local_worker_cpus()
    return len(cpus) if cpus else max(1, (os.cpu_count() or 2) - 1)


@dataclass
class _Live:
    """A study this server process runs: its progress, and how it ended."""

    n_variants: int
    done: int = 0
    failed: str | None = None
    thread: threading.Thread | None = None


class Studies:
    """The studies of one data directory."""

    def __init__(self, data_dir: Path) -> None:
        self.root = data_dir / "studies"
        self._live: dict[str, _Live] = {}
        self._lock = threading.Lock()

    def submit(self, study: Study) -> str:
        """Check every variant (an ``InputError`` names a bad entry) and start the study."""
        n = len(variant_runs(study, "body"))
        study_id = uuid.uuid4().hex[:12]
        out = self.root / study_id
        live = _Live(n)
        thread = threading.Thread(
            target=self._run, args=(study, out, live), name=f"study-{study_id}", daemon=True
        )
        live.thread = thread
        with self._lock:
            self._live[study_id] = live
        thread.start()
        return study_id

    def _run(self, study: Study, out: Path, live: _Live) -> None:
        def progress(done: int, total: int) -> None:
            live.done = done

        try:
            run_study(
                study,
                out,
                source="body",
                scheduler=study_scheduler(),
                workers=local_workers(),
                worker_cpus=local_worker_cpus(),
                show_progress=False,
                on_batch=progress,
            )
        except Exception as err:  # the study's answer says why; the server goes on
            log.exception("study %s failed", out.name)
            live.failed = f"{type(err).__name__}: {err}"

    def ids(self) -> list[str]:
        if not self.root.is_dir():
            return []
        return sorted(p.name for p in self.root.iterdir() if (p / store.STUDY_JSON).is_file())

    def directory(self, study_id: str) -> Path | None:
        out = self.root / study_id
        return out if (out / store.STUDY_JSON).is_file() or study_id in self._live else None

    def public(self, study_id: str) -> StudyPublic | None:
        """The study's answer, or None when there is no such study."""
        out = self.root / study_id
        meta = store.read_study_json(out)
        live = self._live.get(study_id)
        if meta is None and live is None:
            return None
        meta = meta or {}
        statuses: dict[str, int] = meta.get("statuses", {})
        state: StudyState = "running"
        detail = live.failed if live else None
        if detail is not None:
            state = "failed"
        elif meta.get("state") == "finished":
            state = "finished"
        elif live is None or live.thread is None or not live.thread.is_alive():
            state = "interrupted"
        n = int(meta.get("n_variants", live.n_variants if live else 0))
        done = n if state == "finished" else (live.done if live else 0)
        cluster: dict[str, Any] = meta.get("cluster", {})
        wall = meta.get("wall_s")
        return StudyPublic(
            id=study_id,
            name=str(meta.get("study", {}).get("name", "study")),
            state=state,
            n_variants=n,
            done=done,
            completed=int(statuses.get("completed", 0)),
            unstable=int(statuses.get("unstable", 0)),
            errors=int(statuses.get("error", 0)),
            scheduler=str(cluster.get("scheduler", study_scheduler() or "local cluster")),
            started=meta.get("started"),
            finished=meta.get("finished"),
            wall_s=float(wall) if wall is not None else None,
            detail=detail,
        )


_BY_DIR: dict[Path, Studies] = {}
_BY_DIR_LOCK = threading.Lock()


def studies_of(data_dir: Path) -> Studies:
    """The one :class:`Studies` of a data directory in this process."""
    key = data_dir.resolve()
    with _BY_DIR_LOCK:
        if key not in _BY_DIR:
            _BY_DIR[key] = Studies(key)
        return _BY_DIR[key]
