"""`make bench`: a study of 1,000 variants on Dask against a serial loop over the same ones.

A grid of vehicle mass (10) x command delay (10) x inertia error (10: the bench's true
inertia 0.95 to 1.05 of the J_t its controller assumes) on the 100 s ``slopes`` cycle
(30t, bench ``combined``). Both in this run: a serial loop in this process over the same
variants (``controller.studies.variant.run_variant``, the code each task runs), and
``ddtv study run --workers 2`` (a local cluster of two worker processes, its start
included in the wall time). The serial loop runs half its variants before the study and
half after, so a machine whose speed drifts during the run (a shared virtual machine's
does, by 20-40 % over minutes) weighs on both alike. Target: >= 1.8x on a 2-core machine
(a loaded machine lowers both; the load average is printed beside the figures).

The machine's own ceiling is measured too: the same variants split over two plain
processes (``concurrent.futures``, no Dask), started and warmed before the clock starts,
so it is what two cores give this work with no scheduler, no start and no storage. The
study's ratio can come near it, not above it: a ceiling under 1.8x is the machine's (two
virtual CPUs whose numeric work slows each other), not the scheduler's.

``python -m bench.studies [VARIANTS]`` runs a smaller grid (VARIANTS rounded to a cube).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import pyarrow.parquet as pq  # type: ignore[import-untyped]

from controller.procs import single_threaded_children
from controller.studies.model import study_from_document
from controller.studies.resolve import VariantRun, variant_runs
from controller.studies.runner import run_study
from controller.studies.store import RESULTS
from controller.studies.variant import run_variant


def _run_all(runs: list[VariantRun]) -> int:
    for run in runs:
        run_variant(run)
    return len(runs)


def two_processes_s(runs: list[VariantRun]) -> float:
    """Wall time (s) of ``runs`` split in two halves over two warm plain processes, each
    with one BLAS thread as Dask's worker processes have (its nanny sets the same
    variables): an idle BLAS pool's spinning threads would take the other process' core."""
    with single_threaded_children():  # the children import numpy with these
        return _two_processes_s(runs)


def _two_processes_s(runs: list[VariantRun]) -> float:
    with ProcessPoolExecutor(2, mp_context=get_context("spawn")) as pool:
        list(pool.map(_run_all, [runs[:2], runs[2:4]]))  # imports and compiled code loaded
        t0 = time.perf_counter()
        half = len(runs) // 2
        done = sum(pool.map(_run_all, [runs[:half], runs[half:]]))
        elapsed = time.perf_counter() - t0
    assert done == len(runs)
    return elapsed


def grid_study(per_axis: int) -> dict[str, object]:
    return {
        "name": "bench-1000",
        "base": {"profile": "30t", "cycle": "slopes", "bench": "combined"},
        "vary": [
            {"path": "profile.mass_kg", "range": {"from": 25000, "to": 34000, "steps": per_axis}},
            {
                "path": "bench.delays.command_samples",
                "range": {"from": 0, "to": per_axis - 1, "steps": per_axis},
            },
            {
                "path": "bench.nonideal.true_inertia_factor",
                "range": {"from": 0.95, "to": 1.05, "steps": per_axis},
            },
        ],
    }


def main(variants: int = 1000) -> None:
    per_axis = max(2, round(variants ** (1 / 3)))
    study = study_from_document("bench", grid_study(per_axis))
    runs = variant_runs(study, "bench")
    n = len(runs)
    load_before = os.getloadavg()[0]
    half = n // 2
    t0 = time.perf_counter()
    serial_rows = [run_variant(r) for r in runs[:half]]
    serial_s = time.perf_counter() - t0
    pair_s = two_processes_s(runs)
    with tempfile.TemporaryDirectory() as tmp:
        t0, cpu0 = time.perf_counter(), time.process_time()
        outcome = run_study(study, Path(tmp) / "out", workers=2, show_progress=False)
        dask_s, client_cpu_s = time.perf_counter() - t0, time.process_time() - cpu0
        in_task = pq.read_table(Path(tmp) / "out" / RESULTS).column("run_time_s").to_pylist()
    t0 = time.perf_counter()
    serial_rows += [run_variant(r) for r in runs[half:]]
    serial_s += time.perf_counter() - t0
    load_after = os.getloadavg()[0]
    serial = dict(Counter(r["status"] for r in serial_rows))
    print(
        f"study of {n:,} variants (mass x command delay x inertia error, 100 s slopes, 30t,"
        f" combined); statuses serial {serial}, on Dask {outcome.statuses}:"
    )
    print(
        f"  serial loop in one process (half before the study, half after): {serial_s:.1f} s"
        f" = {n / serial_s:.2f} variants/s"
    )
    print(
        f"  ddtv study run --workers 2: {dask_s:.1f} s = {n / dask_s:.2f} variants/s"
        f" ({outcome.tasks} tasks of up to {outcome.batch_size_max} variants, cluster start"
        f" included): {serial_s / dask_s:.2f}x the serial loop (target: >= 1.8x)"
    )
    print(
        f"  the machine's ceiling, two plain warm processes (no Dask, no start): {pair_s:.1f} s"
        f" = {serial_s / pair_s:.2f}x the serial loop; the study reaches"
        f" {100 * pair_s / dask_s:.0f} % of it"
    )
    serial_ms = 1000 * sum(float(r["run_time_s"]) for r in serial_rows) / n
    print(
        f"  a variant takes {serial_ms:.1f} ms in the serial loop and"
        f" {1000 * sum(in_task) / n:.1f} ms in a worker; the study's client (the scheduler"
        f" and storage) used {client_cpu_s:.1f} s of CPU"
    )
    print(f"  load average (1 min) before / after: {load_before:.1f} / {load_after:.1f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1000)
