"""The server's own simulated bench: one controller worker process on this machine.

``ddtv serve --local-bench NAME`` (what ``make serve`` uses) makes sure a bench ``NAME``
exists, gives it a fresh token (the previous local tokens are revoked) and runs
``ddtv controller --server ws://127.0.0.1:PORT/ws/bench --bench sim`` as a child process
with the token in its environment. A worker that exits is started again (after 2 s);
stopping the server sends it SIGTERM, on which the worker e-stops a run going on, waits
for the safe state and exits.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import signal
import sys
from pathlib import Path

from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from controller.data.errors import InputError
from controller.protocol import BENCH_SOCKET_PATH
from server.auth import new_token, token_digest
from server.db.base import transaction
from server.db.models import Bench, Token

log = logging.getLogger("ddtv.local-bench")
RESTART_S = 2.0
STOP_TIMEOUT_S = 20.0


def ensure_bench(
    sessions: sessionmaker[Session], name: str, local: bool = True, secret: str | None = None
) -> tuple[int, str]:
    """The bench ``name`` (created if new) and its token.

    With ``secret`` (a pre-shared one, ``DDTV_BENCHES``): that secret, idempotently: the
    token row with its hash is kept, or revived if it was revoked or expired, and the
    bench's other tokens (one renewed through the API, say) are revoked, so a restart
    leaves the secret the bench's one valid token. A secret that is the token of another
    bench, or not a bench token, is refused (:class:`InputError` naming both). Without
    ``secret``: a new token; for a local bench its older tokens are revoked first.
    """
    with transaction(sessions) as db:
        bench = db.scalars(select(Bench).where(Bench.name == name)).first()
        if bench is None:
            about = "simulated bench run by the server" if local else ""
            bench = Bench(name=name, local=local, description=about)
            db.add(bench)
            db.flush()
        if secret is not None:
            _pin_secret(db, bench, secret)
            return bench.id, secret
        if local:
            _revoke_bench_tokens(db, bench.id)
        made, _row = new_token(db, "bench", "bench", name=f"bench {name}", bench_id=bench.id)
        return bench.id, made


def _pin_secret(db: Session, bench: Bench, secret: str) -> None:
    digest = token_digest(secret)
    row = db.scalars(select(Token).where(Token.token_hash == digest)).first()
    if row is not None and (row.kind != "bench" or row.bench_id != bench.id):
        other = db.get(Bench, row.bench_id) if row.bench_id is not None else None
        owner = f"bench {other.name!r}" if other is not None else f"a token of kind {row.kind}"
        raise InputError(
            "settings",
            f"bench_tokens.{bench.name}",
            f"the secret of bench {bench.name!r} is already in use, by {owner}; "
            "give each bench a secret of its own",
        )
    _revoke_bench_tokens(db, bench.id, keep=row.id if row is not None else None)
    if row is None:
        db.add(
            Token(
                kind="bench",
                token_hash=digest,
                role="bench",
                name=f"bench {bench.name}",
                bench_id=bench.id,
            )
        )
    else:
        row.revoked = False
        row.expires_at = None
    db.flush()


def _revoke_bench_tokens(db: Session, bench_id: int, keep: int | None = None) -> None:
    query = update(Token).where(
        Token.bench_id == bench_id, Token.kind == "bench", Token.revoked.is_(False)
    )
    if keep is not None:
        query = query.where(Token.id != keep)
    db.execute(query.values(revoked=True))


class LocalBench:
    """The worker process of the bench ``name``, its run files under ``data_dir``, talking
    to this server on ``port``; the bench and its token are made in ``sessions``."""

    def __init__(
        self, sessions: sessionmaker[Session], name: str, *, data_dir: Path, port: int
    ) -> None:
        self.sessions = sessions
        self.name = name
        self.data_dir = data_dir
        self.port = port
        self.process: asyncio.subprocess.Process | None = None
        self.starts = 0
        self._task: asyncio.Task[None] | None = None
        self._stopping = False

    @property
    def runs_dir(self) -> str:
        return str((self.data_dir / "benches" / self.name / "runs").resolve())

    def command(self, port: int) -> list[str]:
        return [
            sys.executable,
            "-m",
            "controller.cli",
            "controller",
            "--server",
            f"ws://127.0.0.1:{port}{BENCH_SOCKET_PATH}",
            "--bench",
            "sim",
            "--name",
            self.name,
            "--runs-dir",
            self.runs_dir,
        ]

    async def start(self) -> None:
        self._bench_id, self._token = await asyncio.to_thread(
            ensure_bench, self.sessions, self.name
        )
        self._task = asyncio.create_task(self._keep_running(), name="ddtv-local-bench")

    async def _keep_running(self) -> None:
        while not self._stopping:
            env = {**os.environ, "DDTV_TOKEN": self._token}
            self.process = await asyncio.create_subprocess_exec(*self.command(self.port), env=env)
            self.starts += 1
            log.info("local bench %s: worker started (pid %d)", self.name, self.process.pid)
            code = await self.process.wait()
            if self._stopping:
                return
            log.warning("local bench %s: worker exited (%s); restarting", self.name, code)
            await asyncio.sleep(RESTART_S)

    async def stop(self) -> None:
        self._stopping = True
        proc = self.process
        if proc is not None and proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGTERM)
            try:
                await asyncio.wait_for(proc.wait(), STOP_TIMEOUT_S)
            except TimeoutError:
                log.error("local bench %s: worker did not stop; killing it", self.name)
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                await proc.wait()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
