"""`make bench` (real-time part): the 500 Hz loop with the simulated bench, 60 s, twice.

Runs ``ddtv controller run --bench sim --pace realtime`` on a 60 s cycle (the first 60 s of
``straight``), once on an idle machine and once while another process keeps one core busy,
and prints the loop statistics the run stored (``loop_stats.json``) and the CPU it used.
The loop runs in a process of its own and the simulated bench in another (they exchange
the bench's CAN frames over the ``ddtv_unix`` bus), as under the server.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

ROOT = Path(__file__).resolve().parents[1]
DDTV = Path(sys.executable).with_name("ddtv")


def save_cycle(
    path: Path, t_s: ArrayLike, slope_deg: ArrayLike, v_target_kmh: ArrayLike, fmt: Sequence[str]
) -> None:
    """A time cycle CSV (``t_s, slope_deg, v_target_kmh``), each column written by ``fmt``."""
    np.savetxt(
        path,
        np.column_stack([t_s, slope_deg, v_target_kmh]),
        fmt=list(fmt),
        delimiter=",",
        header="t_s,slope_deg,v_target_kmh",
        comments="",
    )


def write_cycle(path: Path, seconds: float) -> None:
    from controller.data.builtin import load_cycle

    c = load_cycle("straight")
    n = round(seconds * 500) + 1
    assert c.v_target_kmh is not None
    save_cycle(path, c.t_s[:n], c.slope_deg[:n], c.v_target_kmh[:n], ["%.3f", "%.4f", "%.4f"])


def one_run(
    cycle: Path,
    out: Path,
    loaded: bool = False,
    profile: str = "30t",
    options: Sequence[str] = (),
) -> dict[str, Any]:
    """``ddtv controller run --bench sim --pace realtime`` of ``profile`` on ``cycle`` (with
    ``options``, more of its options: ``--terrain dry-sand``), while another process keeps
    one core busy if ``loaded``: the loop statistics it stored (``loop_stats.json``), the CPU
    it used (``cpu_pct_of_one_core``) and how it ended (``status``, from ``meta.json``)."""
    load = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if loaded else None
    try:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(
            [
                str(DDTV),
                "controller",
                "run",
                "--bench",
                "sim",
                "--profile",
                profile,
                "--cycle",
                str(cycle),
                *options,
                "--out",
                str(out),
                "--pace",
                "realtime",
            ],
            check=False,
            capture_output=True,
            cwd=ROOT,
        )
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    finally:
        if load is not None:
            load.kill()
            load.wait()
    stats: dict[str, Any] = json.loads((out / "loop_stats.json").read_text())
    meta = json.loads((out / "meta.json").read_text())
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    stats["cpu_pct_of_one_core"] = 100.0 * cpu / wall
    stats["status"] = meta["status"] + (f": {meta.get('detail')}" if meta.get("reason") else "")
    return stats


def main(seconds: float = 60.0) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        cycle = Path(tmp) / "cycle.csv"
        write_cycle(cycle, seconds)
        for loaded in (False, True):
            s = one_run(cycle, Path(tmp) / f"run-{loaded}", loaded)
            label = "one core loaded" if loaded else "idle"
            print(
                f"real-time loop, 500 Hz, {seconds:.0f} s with the simulated bench ({label}):"
                f" period error p50 {s['period_error_p50_us']} / p99 "
                f"{s['period_error_p99_us']} / p99.9 {s['period_error_p999_us']} / max "
                f"{s['period_error_max_us']} us, overruns {s['overruns']} (skipped "
                f"{s['skipped']}), compute p99 {s['compute_p99_us']} us, CAN round trip p50 "
                f"{s['can_rtt_p50_us']} us, CPU {s['cpu_pct_of_one_core']:.0f} % of a core;"
                f" run {s['status']} (targets: p99 < 300 us, p99.9 < 1000 us, no overrun"
                f" idle)"
            )


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0)
