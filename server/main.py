"""The FastAPI application: ``create_app(settings)``; ``ddtv serve`` runs it with uvicorn."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from controller import __version__
from server.api.routes import (
    auth,
    bench_jobs,
    benches,
    cycles,
    estop,
    profiles,
    recordings,
    reports,
    runs,
    schedules,
    studies,
    ws,
)
from server.context import AppContext
from server.origin import OriginCheck
from server.settings import Settings
from server.uploads import REQUEST_MAX_BYTES


def create_app(settings: Settings, ctx: AppContext | None = None) -> FastAPI:
    """The app; migrates, seeds and starts the hub (and the local bench) on startup."""
    context = ctx or AppContext(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        context.prepare()
        await context.startup()
        try:
            yield
        finally:
            await context.shutdown()

    app = FastAPI(
        title="DDTV Bench",
        version=__version__,
        description="Test-campaign server of a dual-dynamometer load-emulation bench for "
        "dual-motor electric-drive tracked vehicles.",
        lifespan=lifespan,
        max_body_size=REQUEST_MAX_BYTES,
    )
    app.state.ctx = context
    app.add_middleware(OriginCheck, public_url=context.settings.public_url)
    for module in (
        estop,
        auth,
        profiles,
        cycles,
        benches,
        bench_jobs,
        schedules,
        runs,
        reports,
        recordings,
        studies,
        ws,
    ):
        app.include_router(module.router)
    from server.frontend import mount_frontend

    mount_frontend(app)
    return app
