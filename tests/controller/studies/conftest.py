"""A small study on a short cycle, its run on a local cluster, and a cluster of processes
(``dask scheduler`` and two ``dask worker``) on 127.0.0.1 started here.

Kept small for a shared 2-core machine: 12 variants of a 3 s cycle."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from controller.data.builtin import builtin_cycle_csv
from controller.studies.cli import load_study
from controller.studies.runner import run_study

DASK = Path(sys.executable).with_name("dask")
CYCLE_S = 3.0
ENV = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1"}


@pytest.fixture(scope="session")
def study_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """12 variants: mass x command delay x true inertia factor on a 3 s straight cycle."""
    folder = tmp_path_factory.mktemp("study")
    lines = builtin_cycle_csv("straight").decode().splitlines()
    cycle = folder / "short.csv"
    cycle.write_text("\n".join(lines[: int(CYCLE_S * 500) + 2]) + "\n")
    path = folder / "study.yaml"
    path.write_text(
        f"name: small\nbase: {{profile: 20t, cycle: {cycle}, bench: combined}}\n"
        "vary:\n"
        "  - {path: profile.mass_kg, values: [18000, 22000]}\n"
        "  - {path: bench.delays.command_samples, range: {from: 0, to: 2, steps: 3}}\n"
        "  - path: bench.nonideal.true_inertia_factor\n"
        "    distribution: {kind: normal, mean: 1.0, sd: 0.03, samples: 2}\n"
        "seed: 3\n"
    )
    return path


@pytest.fixture(scope="session")
def local_run(study_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The study on a local cluster of two worker processes."""
    out = tmp_path_factory.mktemp("local") / "out"
    run_study(load_study(str(study_file)), out, workers=2, batch_size=2, show_progress=False)
    return out


@dataclass
class Cluster:
    address: str
    scheduler_file: Path
    processes: list[subprocess.Popen[bytes]]

    def add_worker(self, name: str) -> subprocess.Popen[bytes]:
        """One more worker process (no nanny: killed, it stays dead)."""
        worker = subprocess.Popen(
            [
                str(DASK),
                "worker",
                "--scheduler-file",
                str(self.scheduler_file),
                "--name",
                name,
                "--nthreads",
                "1",
                "--no-nanny",
                "--no-dashboard",
                "--host",
                "127.0.0.1",
            ],
            env=ENV,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        self.processes.append(worker)
        return worker


def _wait_for(path: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.is_file() or not path.read_text().strip():
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {path} after {timeout_s} s")
        time.sleep(0.2)


@pytest.fixture(scope="session")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1."""
    import json

    folder = tmp_path_factory.mktemp("cluster")
    scheduler_file = folder / "scheduler.json"
    scheduler = subprocess.Popen(
        [
            str(DASK),
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(scheduler_file),
        ],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    c = Cluster("", scheduler_file, [scheduler])
    try:
        _wait_for(scheduler_file, 60)
        c.address = json.loads(scheduler_file.read_text())["address"]
        c.add_worker("w1")
        c.add_worker("w2")
        yield c
    finally:
        for p in reversed(c.processes):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in c.processes:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
