"""Run a study's variants on Dask: a ``LocalCluster`` on this machine, or a scheduler's.

Dask does the scheduling (no scheduler of our own): each task is a batch of variants
(:func:`batches`: about :data:`TASK_S` of work, so the per-task overhead of a few ms stays
well under 5 %), submitted with ``retries=1``; a task on a worker that is lost is run again
by the scheduler on another (a local cluster allows it once:
``distributed.scheduler.allowed-failures``). Finished tasks' rows are stored every few
seconds (``controller.studies.store.PartWriter``), so ``resume`` skips what is stored.
"""

from __future__ import annotations

import datetime as dt
import importlib.util
import logging
import math
import os
import platform
import socket
import sys
import time
import uuid
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controller import __version__
from controller.data.errors import InputError
from controller.studies import store
from controller.studies.model import Study, study_document
from controller.studies.progress import StudyProgress
from controller.studies.resolve import VariantRun, variant_runs
from controller.studies.variant import run_batch

TASK_S = 2.0
"""Work per task (s): Dask's few ms a task (and the client's share of the machine) are then
well under 5 % of it, and the last tasks still balance across the workers."""
SAMPLES_PER_S = 500_000.0
"""Batch speed of one core (samples/s), for sizing tasks: measured on this 2-core machine
(a 100 s cycle of 50,000 samples in about 0.1 s); a faster core just gets longer tasks."""
VARIANT_OVERHEAD_S = 0.01
"""Per variant beyond the samples: validation, the analysis' filters."""
MIN_TASK_S = 0.25
"""The last batches' work (s) at least: smaller ones would cost more in overhead than they
save in balance."""
TASKS_PER_WORKER = 4
"""At least this many tasks a worker, so the last ones balance and the bar moves."""


LOCAL_CLUSTER_CONFIG = {
    "distributed.scheduler.allowed-failures": 1,
    # A worker's nanny sets MALLOC_TRIM_THRESHOLD_=65536, which turns off glibc's adaptive
    # mmap threshold: each chunk's arrays then come fresh from the kernel, page-faulted and
    # zeroed, and a variant takes 1.7x as long (measured: 0.18 s against 0.105 s). A study's
    # memory is bounded by its chunks anyway.
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    # The worker's statistical profiler takes the GIL every 10 ms to walk the task's stack:
    # about 50 context switches a variant, and a variant 10-25 % slower (measured).
    "distributed.worker.profile.enabled": False,
    # Each worker's and the scheduler's periodic checks take the GIL from the task and a
    # share of the two cores: at Dask's defaults a busy worker used 47-57 ms of CPU a second
    # beside its task and the client (scheduler and nannies) 65-71 ms/s; with these, 10 and
    # 15 ms/s (docs/performance.md, "Studies"). Ticks still catch a blocked loop (3 s limit),
    # and a study's memory is bounded by its chunks, so a 1 s memory check is enough.
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    # Tasks are queued on the scheduler and shrink at the end: nothing for stealing to move.
    "distributed.scheduler.work-stealing": False,
}
"""Dask settings of the local cluster (docs/studies.md: the same for a cluster of yours)."""


class ClusterError(RuntimeError):
    """The scheduler could not be reached, or has no workers."""


@dataclass
class StudyOutcome:
    """How a study run went (``ddtv study run --json``)."""

    out_dir: str
    n_variants: int
    n_run: int
    n_skipped: int
    statuses: dict[str, int]
    wall_s: float
    cluster: str
    workers: int
    tasks: int = 0
    batch_size_max: int = 0
    dashboard: str | None = None
    notes: list[str] = field(default_factory=list)


def variant_cost_s(run: VariantRun) -> float:
    return run.cycle_samples / SAMPLES_PER_S + VARIANT_OVERHEAD_S


def batches(
    runs: Sequence[VariantRun], workers: int, batch_size: int | None = None
) -> list[list[VariantRun]]:
    """Consecutive variants, about :data:`TASK_S` of work a batch (or ``batch_size``
    variants), and at least :data:`TASKS_PER_WORKER` batches a worker when there are
    enough variants. Towards the end the batches shrink (each at most the remaining work
    over ``2 workers``, down to :data:`MIN_TASK_S`), so the workers finish together."""
    if batch_size is not None:
        return [list(runs[i : i + batch_size]) for i in range(0, len(runs), batch_size)]
    n = max(1, workers)
    cap = max(1, math.ceil(len(runs) / (TASKS_PER_WORKER * n)))
    remaining = sum(variant_cost_s(run) for run in runs)
    out: list[list[VariantRun]] = []
    current: list[VariantRun] = []
    cost = 0.0
    for run in runs:
        if not current:
            target = min(TASK_S, max(MIN_TASK_S, remaining / (2 * n)))
        current.append(run)
        cost += variant_cost_s(run)
        if cost >= target or len(current) >= cap:
            out.append(current)
            remaining -= cost
            current, cost = [], 0.0
    if current:
        out.append(current)
    return out


def bokeh_installed() -> bool:
    """Dask's dashboard needs bokeh, which ddtv does not depend on (docs/studies.md)."""
    return importlib.util.find_spec("bokeh") is not None


@contextmanager
def open_client(
    scheduler: str | None, workers: int | None, worker_cpus: Sequence[int] | None = None
) -> Iterator[tuple[Any, str]]:
    """A Dask client: of ``scheduler`` (tcp://HOST:PORT), else of a new local cluster of
    ``workers`` single-threaded worker processes (default: one per core), each pinned to
    ``worker_cpus`` when given (:class:`~controller.studies.affinity.PinWorkers`)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as err:
            raise ClusterError(f"cannot reach the scheduler {scheduler}: {err}") from None
        with client:
            yield client, scheduler
        return
    n = workers or os.cpu_count() or 1
    with (
        dask.config.set(LOCAL_CLUSTER_CONFIG),
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            # a free port for the scheduler's HTTP routes (8787 may be another's); the
            # dashboard on them only with bokeh
            dashboard_address="127.0.0.1:0",
            scheduler_kwargs={"dashboard": bokeh_installed()},
            silence_logs=logging.CRITICAL,
        ) as cluster,
        Client(cluster) as client,
    ):
        where = f"local ({n} worker processes)"
        if worker_cpus is not None:
            from controller.studies.affinity import PinWorkers

            client.register_plugin(PinWorkers(worker_cpus))
            where += f" on CPUs {','.join(str(c) for c in sorted(worker_cpus))}"
        yield client, where


def _dashboard(client: Any) -> str | None:
    if not bokeh_installed():
        return None
    try:
        link = client.dashboard_link
    except (KeyError, AttributeError):
        return None
    return str(link) if link else None


def machine() -> dict[str, Any]:
    """Where the study was started (its client; workers may be elsewhere)."""
    return {
        "hostname": socket.gethostname(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "cpu_count": os.cpu_count(),
    }


def _prepare(out: Path, doc: dict[str, Any], resume: bool, source: str) -> None:
    """``out`` ready for the study: new, or (``resume``) holding the same study."""
    held = store.read_study_json(out)
    if held is not None and not resume:
        raise InputError(str(out), "(directory)", "holds a study: give --resume or another --out")
    if held is not None and held.get("study_sha256") != store.study_sha256(doc):
        raise InputError(source, "(document)", f"not the study stored in {out}: cannot resume")
    out.mkdir(parents=True, exist_ok=True)


def _versions() -> dict[str, str]:
    from importlib.metadata import version

    return {"ddtv": __version__} | {
        name: version(name) for name in ("dask", "distributed", "numpy", "pyarrow")
    }


def run_study(
    study: Study,
    out: Path,
    *,
    source: str = "study",
    scheduler: str | None = None,
    workers: int | None = None,
    worker_cpus: Sequence[int] | None = None,
    resume: bool = False,
    batch_size: int | None = None,
    show_progress: bool = True,
    on_batch: Callable[[int, int], None] | None = None,
    on_start: Callable[[str, int, str | None, Sequence[str]], None] | None = None,
) -> StudyOutcome:
    """Run every variant of ``study`` (all checked first: a bad one is an ``InputError``
    and nothing runs) and write ``out/results.parquet`` and ``out/study.json``.

    ``worker_cpus``: a local cluster's workers run on these CPUs only (a bench PC keeps them
    off its loop's core); a scheduler's workers are its own.
    ``on_start(cluster, workers, dashboard, notes)`` is called once the cluster is up;
    ``on_batch(done, total)`` after each finished task (tests use it)."""
    runs = variant_runs(study, source)
    doc = study_document(study)
    _prepare(out, doc, resume, source)
    schema = store.results_schema(runs)
    done = set(store.stored(out, schema).column("variant").to_pylist()) if resume else set()
    todo = [r for r in runs if r.index not in done]
    meta = _start_meta(study, doc, runs, source)
    store.write_study_json(out, meta)
    t0 = time.perf_counter()
    outcome = StudyOutcome(
        str(out), len(runs), len(todo), len(done), {}, 0.0, "none (every variant was stored)", 0
    )
    if not bokeh_installed():
        outcome.notes.append("no Dask dashboard: it needs bokeh, which is not installed")
    if todo:
        with open_client(scheduler, workers, worker_cpus) as (client, where):
            outcome.cluster, outcome.workers = where, _workers(client)
            outcome.dashboard = _dashboard(client)
            if on_start is not None:
                on_start(where, outcome.workers, outcome.dashboard, outcome.notes)
            work = batches(todo, outcome.workers, batch_size)
            outcome.tasks = len(work)
            outcome.batch_size_max = max(len(b) for b in work)
            progress = StudyProgress(len(runs), len(done), enabled=show_progress)
            _run_batches(client, work, out, schema, progress, on_batch)
    rows = store.stored(out, schema)
    store.finish(out, rows)
    outcome.wall_s = time.perf_counter() - t0
    outcome.statuses = dict(Counter(rows.column("status").to_pylist()))
    meta.update(
        state="finished",
        finished=_now(),
        versions=_versions(),
        cluster={"scheduler": outcome.cluster, "workers": outcome.workers, "tasks": outcome.tasks},
        statuses=outcome.statuses,
        wall_s=outcome.wall_s,
    )
    store.write_study_json(out, meta)
    return outcome


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def _start_meta(
    study: Study, doc: dict[str, Any], runs: Sequence[VariantRun], source: str
) -> dict[str, Any]:
    """``study.json`` while the study runs: the study, the software, seeds, the machine."""
    return {
        "study": doc,
        "study_sha256": store.study_sha256(doc),
        "source": source,
        "software_version": __version__,
        "seeds": {"study": study.seed, "bench": sorted({r.bench.get("seed", 0) for r in runs})},
        "machine": machine(),
        "n_variants": len(runs),
        "started": _now(),
        "state": "running",
    }


def _workers(client: Any) -> int:
    try:
        client.wait_for_workers(1, timeout=60)
    except TimeoutError:
        raise ClusterError("the scheduler has no workers (waited 60 s)") from None
    return max(1, len(client.scheduler_info(n_workers=-1)["workers"]))


def _run_batches(
    client: Any,
    work: list[list[VariantRun]],
    out: Path,
    schema: Any,
    progress: StudyProgress,
    on_batch: Callable[[int, int], None] | None,
) -> None:
    """Submit every batch, store each one's rows as it finishes."""
    from distributed import as_completed

    token = f"ddtv-study-{uuid.uuid4().hex[:12]}"  # one study's keys, apart from another's
    futures = [
        client.submit(run_batch, batch, retries=1, pure=False, key=f"{token}-{batch[0].index}")
        for batch in work
    ]
    with progress, store.PartWriter(out, schema) as parts:
        for future in as_completed(futures):
            rows = future.result()
            parts.add(rows)
            progress.advance(len(rows))
            if on_batch is not None:
                on_batch(progress.done, progress.total)
            future.release()
