"""`python -m bench.reports`: the report writers on a 1 h run. Prints figures; asserts nothing.

The 1 h run (1.8 M rows at 500 Hz, the worker's 23 run-file columns) is a simulated 100 s
block (30 t on the ``combined`` bench, from rest to rest on the flat, so the seams are
smooth) repeated 36 times with ``t_s`` and ``k`` shifted, streamed as chunks of 10,000 rows:
never one array. Each writer runs in a fresh process, so its peak RSS (``ru_maxrss``: the
interpreter, its imports and the writer) is its own:

* ``run_csv`` consumed into a null sink;
* ``write_run_mf4`` to a file;
* ``validate_run`` (the Section 6.2 replay of the whole hour), whose result is saved for
* ``write_run_pdf`` with that validation (its figures from one streamed pass).

Targets: CSV and PDF each under 10 s and 500 MB.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BLOCK_S = 100.0
REPEATS = 36  # 1 h
CHUNK_ROWS = 10_000
TARGETS = {"csv": (10.0, 500.0), "pdf": (10.0, 500.0)}  # s, MB
WRITERS = ("csv", "mf4", "validation", "pdf")


def peak_rss_mb() -> float:
    """This process's peak resident set size (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def make_block(workdir: Path) -> None:
    """Simulate the 100 s block; save its run-file rows and the record's JSON parts."""
    from controller.analysis.summary import summarise
    from controller.data.builtin import load_bench, load_profile
    from controller.data.synthetic import Segment, build_cycle
    from controller.jsonsafe import json_safe
    from controller.sim.run import simulate

    profile, bench = load_profile("30t"), load_bench("combined")
    cycle = build_cycle(
        "bench-100s",
        [
            Segment(5, 0),
            Segment(30, 30, 5, 10),
            Segment(30, 20, -5, 5),
            Segment(30, 0, 0, 10),
            Segment(5, 0),
        ],
    )
    sim = simulate(profile, bench, cycle)
    assert sim.rows is not None and sim.rows.shape[0] == round(BLOCK_S * 500)
    n = sim.rows.shape[0]
    extra = np.column_stack([np.arange(n, dtype=np.float64), np.ones(n), np.zeros((n, 2))])
    np.save(workdir / "block.npy", np.hstack([sim.rows, extra]))
    samples = n * REPEATS
    doc = {
        "meta": {
            "run_id": "bench-1h",
            "state": "completed",
            "reason": None,
            "detail": "",
            "bench_name": bench.name,
            "pace": "fast",
            "controller": "speed-tracking",
            "profile_name": profile.name,
            "profile_version": 1,
            "cycle_name": f"{cycle.name} x {REPEATS}",
            "cycle_sha256": cycle.sha256,
            "seed": bench.seed,
            "samples": samples,
        },
        "profile": profile.model_dump(mode="json"),
        "bench": bench.model_dump(mode="json"),
        # the 100 s block's analysis: the writers' cost does not depend on these numbers
        "summary": json_safe(summarise(sim)),
    }
    (workdir / "record.json").write_text(json.dumps(doc))


def load_record(workdir: Path) -> Any:
    """The 1 h RunRecord: the saved block repeated, t_s and k shifted, chunk by chunk."""
    from controller.data.rundata import RUN_FILE_COLUMNS
    from server.reports.record import FloatArray, RunRecord

    block = np.load(workdir / "block.npy")
    doc = json.loads((workdir / "record.json").read_text())
    n = block.shape[0]
    i_t, i_k = RUN_FILE_COLUMNS.index("t_s"), RUN_FILE_COLUMNS.index("k")

    def chunks() -> Iterator[FloatArray]:
        for r in range(REPEATS):
            for i in range(0, n, CHUNK_ROWS):
                part = block[i : i + CHUNK_ROWS].copy()
                part[:, i_t] += r * BLOCK_S
                part[:, i_k] += r * n
                yield part

    return RunRecord(
        meta=doc["meta"],
        profile=doc["profile"],
        bench=doc["bench"],
        summary=doc["summary"],
        columns=RUN_FILE_COLUMNS,
        chunks=chunks,
    )


def _csv(record: Any, workdir: Path) -> str:
    from server.reports.csv import run_csv

    written = sum(len(b) for b in run_csv(record))
    return f"{written / 1e6:.0f} MB of CSV"


def _mf4(record: Any, workdir: Path) -> str:
    from server.reports.mf4 import write_run_mf4

    path = workdir / "run.mf4"
    write_run_mf4(record, path)
    return f"{path.stat().st_size / 1e6:.0f} MB file"


def _validation(record: Any, workdir: Path) -> str:
    from controller.data.bench import BenchConfig
    from controller.data.profile import VehicleProfile
    from server.reports.validation import validate_run

    profile = VehicleProfile.model_validate(record.profile)
    bench = BenchConfig.model_validate(record.bench)
    v = validate_run(profile, bench, record.chunks, record.columns)
    np.savez(
        workdir / "validation.npz",
        t_s=v.t_s,
        simulated=v.simulated_rad_s,
        recorded=v.recorded_rad_s,
        doc=json.dumps(v.as_dict()),
    )
    return f"RMSE left {v.left.rmse_rad_s:.2e} rad/s over {v.t_s.shape[0]:,} samples"


def _pdf(record: Any, workdir: Path) -> str:
    from controller.sim.validation import ModelValidation, SpeedFit
    from server.reports.pdf import write_run_pdf

    saved = np.load(workdir / "validation.npz")
    doc = json.loads(str(saved["doc"]))
    validation = ModelValidation(
        status=doc["status"],
        left=SpeedFit(**doc["left"]),
        right=SpeedFit(**doc["right"]),
        t_s=saved["t_s"],
        simulated_rad_s=saved["simulated"],
        recorded_rad_s=saved["recorded"],
    )
    path = workdir / "run.pdf"
    write_run_pdf(record, path, validation)
    return f"{path.stat().st_size / 1e6:.1f} MB file"


CHILDREN: dict[str, Callable[[Any, Path], str]] = {
    "csv": _csv,
    "mf4": _mf4,
    "validation": _validation,
    "pdf": _pdf,
}


def child(writer: str, workdir: Path) -> None:
    """One writer in this (fresh) process; prints its figures as JSON."""
    import server.reports  # noqa: F401 (imports count as the baseline, not the writer)

    record = load_record(workdir)
    baseline = peak_rss_mb()
    t0 = time.perf_counter()
    note = CHILDREN[writer](record, workdir)
    elapsed = time.perf_counter() - t0
    print(json.dumps({"s": elapsed, "peak_mb": peak_rss_mb(), "base_mb": baseline, "note": note}))


def run_child(writer: str, workdir: Path) -> dict[str, Any]:
    out = subprocess.run(
        [sys.executable, "-m", "bench.reports", "--child", writer, str(workdir)],
        check=True,
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def main() -> None:
    if len(sys.argv) == 4 and sys.argv[1] == "--child":
        child(sys.argv[2], Path(sys.argv[3]))
        return
    print("DDTV Bench: report writers on a 1 h run (1.8 M rows x 23 columns at 500 Hz)\n")
    # about 0.6 GB at the peak (the MF4 and asammdf's temporary file): not in the repository
    with tempfile.TemporaryDirectory(prefix="ddtv-bench-reports-") as tmp:
        workdir = Path(tmp)
        make_block(workdir)
        for writer in WRITERS:
            r = run_child(writer, workdir)
            target = TARGETS.get(writer)
            goal = f" (target < {target[0]:g} s, < {target[1]:g} MB)" if target else ""
            print(
                f"report {writer} 1h: {r['s']:.1f} s, peak RSS {r['peak_mb']:.0f} MB"
                f" (imports and record {r['base_mb']:.0f} MB); {r['note']}{goal}"
            )


if __name__ == "__main__":
    main()
