"""What the running server holds: settings, the database, the hub, the local bench."""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from datetime import timedelta

from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from server.auth import ensure_first_admin
from server.db.base import make_engine, make_sessionmaker, transaction
from server.db.migrate import upgrade
from server.hub import Hub, HubStore
from server.local_bench import LocalBench, ensure_bench
from server.runs import compute_validation
from server.seed import seed
from server.settings import Settings
from server.token_cache import TokenCache

log = logging.getLogger("ddtv.server")


class AppContext:
    """The server's parts, composed: each gets what it needs, none gets the context.

    ``store``: how the hub's database access is made from the session factory (a test may
    give a :class:`HubStore` of its own, a slow one, say).
    """

    def __init__(
        self,
        settings: Settings,
        store: Callable[[sessionmaker[Session]], HubStore] = HubStore,
    ) -> None:
        self.settings = settings
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        self.engine: Engine = make_engine(settings.sqlalchemy_url)
        self.sessions: sessionmaker[Session] = make_sessionmaker(self.engine)
        self.hub = Hub(settings, store(self.sessions), after_run=self.after_run)
        self.local_bench: LocalBench | None = None
        self.signin_secret: str | None = None
        self.tokens = TokenCache()
        """Who is behind each live session and API token, in memory (the e-stop's check)."""
        self.estop_lookups = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ddtv-estop")
        """The e-stop's own thread for a token the cache does not know (never the shared
        pool, which a flood of requests may fill)."""
        self._analysis = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ddtv-analysis")
        self._jobs = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ddtv-jobs")
        self.loop: asyncio.AbstractEventLoop | None = None
        self.stopping = threading.Event()
        """Set when the server shuts down: a job waiting on a bench gives up (server.jobs)."""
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
        self.loop = asyncio.get_running_loop()
        await asyncio.to_thread(self.tokens.load, self.sessions)
        for name, secret in self.settings.bench_tokens.items():
            await asyncio.to_thread(ensure_bench, self.sessions, name, False, secret)
        await self.hub.start()
        if self.settings.local_bench:
            self.local_bench = LocalBench(
                self.sessions,
                self.settings.local_bench,
                data_dir=self.settings.data_dir,
                port=self.settings.port,
            )
            await self.local_bench.start()

    async def shutdown(self) -> None:
        self.stopping.set()
        if self.local_bench is not None:
            await self.local_bench.stop()
        await self.hub.stop()
        for fut in list(self._pending):
            try:
                await asyncio.wait_for(asyncio.wrap_future(fut), timeout=30)
            except Exception:
                log.exception("post-run analysis did not finish")
        self._analysis.shutdown(wait=True)
        self.estop_lookups.shutdown(wait=False)
        self._jobs.shutdown(wait=True)
        self.engine.dispose()

    def drop_credentials(
        self,
        *,
        token_ids: Iterable[int] = (),
        user_ids: Iterable[int] = (),
        bench_ids: Iterable[int] = (),
    ) -> None:
        """Tokens revoked, users signed out, disabled or changed, bench tokens renewed
        (committed already): forget them and close the sockets that depend on them. Callable
        from any thread; the sockets close on the event loop right after."""
        tokens, users, benches = set(token_ids), set(user_ids), set(bench_ids)
        for token_id in tokens:
            self.tokens.forget_token(token_id)
        for user_id in users:
            self.tokens.forget_user(user_id)

        async def close() -> None:
            await self.hub.close_links(tokens, benches)
            await self.hub.fanout.close_signed_out(tokens, users)

        if self.loop is not None and not self.loop.is_closed():
            asyncio.run_coroutine_threadsafe(close(), self.loop)

    def submit_job(self, job_id: int) -> None:
        """Run the bench job ``job_id`` (identification, verification) in the background,
        after the ones before it (one at a time, after the commit that queued it)."""
        from server.jobs import run_job

        fut = self._jobs.submit(run_job, self.sessions, job_id, self.stopping)
        self._pending.add(fut)
        fut.add_done_callback(self._pending.discard)

    def after_run(self, run_id: int) -> None:
        """Compute the run's model validation (Section 6.2) in the background."""
        fut = self._analysis.submit(compute_validation, self.sessions, run_id)
        self._pending.add(fut)
        fut.add_done_callback(self._pending.discard)
