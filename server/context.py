"""What the running server holds: settings, the database, the hub, the local bench."""

from __future__ import annotations

import asyncio
import logging
from concurrent.futures import Future, ThreadPoolExecutor
from datetime import timedelta

from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from server.auth import ensure_first_admin
from server.db.base import make_engine, make_sessionmaker, transaction
from server.db.migrate import upgrade
from server.hub import Hub
from server.local_bench import LocalBench
from server.seed import seed
from server.settings import Settings

log = logging.getLogger("ddtv.server")


class AppContext:
    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        self.engine: Engine = make_engine(settings.sqlalchemy_url)
        self.sessions: sessionmaker[Session] = make_sessionmaker(self.engine)
        self.hub = Hub(self)
        self.local_bench: LocalBench | None = None
        self.signin_secret: str | None = None
        self._analysis = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ddtv-analysis")
        self._pending: set[Future[None]] = set()

    def prepare(self) -> None:
        """Migrate to head, seed, and create the first admin (synchronous, before serving)."""
        upgrade(self.engine)
        with transaction(self.sessions) as db:
            seed(db)
            self.signin_secret = ensure_first_admin(
                db, timedelta(hours=self.settings.signin_link_hours)
            )

    @property
    def signin_url(self) -> str | None:
        if self.signin_secret is None:
            return None
        return f"{self.settings.base_url}/signin?token={self.signin_secret}"

    async def startup(self) -> None:
        from server.local_bench import ensure_bench

        for name, secret in self.settings.bench_tokens.items():
            await asyncio.to_thread(ensure_bench, self, name, False, secret)
        await self.hub.start()
        if self.settings.local_bench:
            self.local_bench = LocalBench(self)
            await self.local_bench.start()

    async def shutdown(self) -> None:
        if self.local_bench is not None:
            await self.local_bench.stop()
        await self.hub.stop()
        for fut in list(self._pending):
            try:
                await asyncio.wait_for(asyncio.wrap_future(fut), timeout=30)
            except Exception:
                log.exception("post-run analysis did not finish")
        self._analysis.shutdown(wait=True)
        self.engine.dispose()

    def after_run(self, run_id: int) -> None:
        """Compute the run's model validation (Section 6.2) in the background."""
        from server.runs import compute_validation

        fut = self._analysis.submit(compute_validation, self.sessions, run_id)
        self._pending.add(fut)
        fut.add_done_callback(self._pending.discard)
