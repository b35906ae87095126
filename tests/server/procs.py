"""``ddtv`` as a subprocess (the worker, the server), killed or stopped at will, and the
tokens and headers to talk to it."""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import IO

import httpx

from controller.cli import main as cli_main
from tests.server.conftest import Local, wait_for

ROOT = Path(__file__).resolve().parents[2]


class Proc:
    """A ``ddtv`` subprocess with its output in a log file (shown when a test fails)."""

    def __init__(self, args: list[str], log: Path, env: dict[str, str] | None = None) -> None:
        self.log = log
        self._out: IO[bytes] = log.open("ab")
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "controller.cli", *args],
            cwd=ROOT,
            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
            stdout=self._out,
            stderr=subprocess.STDOUT,
        )

    @property
    def alive(self) -> bool:
        return self.popen.poll() is None

    def kill(self) -> None:
        """SIGKILL: the process gets no chance to clean up."""
        if self.alive:
            self.popen.send_signal(signal.SIGKILL)
        self.popen.wait(30)
        self._out.close()

    def stop(self, timeout: float = 20.0) -> None:
        """SIGTERM (the worker e-stops a run going on), SIGKILL if it does not exit."""
        if self.alive:
            self.popen.send_signal(signal.SIGTERM)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
        self.popen.wait(30)
        self._out.close()

    def tail(self, lines: int = 40) -> str:
        with contextlib.suppress(OSError):
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])
        return ""


def start_worker(ws_url: str, token: str, name: str, runs_dir: Path, log: Path) -> Proc:
    return Proc(
        [
            "controller",
            "--server",
            ws_url,
            "--bench",
            "sim",
            "--name",
            name,
            "--runs-dir",
            str(runs_dir),
        ],
        log,
        env={"DDTV_TOKEN": token},
    )


class ServerProc(Local):
    """``ddtv serve`` on a fixed port and data directory, killed and restarted at will."""

    def __init__(self, port: int, data_dir: Path, log: Path) -> None:
        self.port, self.data_dir, self.log = port, data_dir, log
        self.proc: Proc | None = None

    def start(self, token: str) -> ServerProc:
        self.proc = Proc(
            ["serve", "--port", str(self.port), "--data-dir", str(self.data_dir)],
            self.log,
            env={"DDTV_LOST_LINK_S": "10"},
        )

        def up() -> bool:
            assert self.proc is not None
            if not self.proc.alive:
                raise AssertionError(f"the server exited:\n{self.proc.tail()}")
            try:
                r = httpx.get(f"{self.url}/api/benches", headers=bearer(token), timeout=2)
            except httpx.TransportError:
                return False
            return r.status_code == 200

        wait_for(up, "the server to answer", timeout=30)
        return self

    def kill(self) -> None:
        assert self.proc is not None
        self.proc.kill()

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.stop()


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def ddtv_token(data_dir: Path, role: str) -> str:
    """``ddtv token create --role ROLE --data-dir DIR`` (in this process: it is quick)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli_main(["token", "create", "--role", role, "--data-dir", str(data_dir)]) == 0
    return out.getvalue().split()[-1]
