"""Browser tests of the operator console: Debian's Chromium driven by Playwright (sync API)
against a live server (uvicorn in a thread) with a live simulated bench (the real controller
worker in a thread), both from ``tests/server/conftest.py``.

One server and one bench serve the whole session (starting them costs seconds); every test
makes its own names, so none depends on another. Every page a test opens fails the test on
a request to anywhere but 127.0.0.1 and on any error in the browser console; a test that
makes the server answer 4xx on purpose (the sign-in check before signing in, a field the
server refuses) says which status it expects, since Chromium logs each such answer as a
console error.
"""

from __future__ import annotations

import io
import os
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx
import pytest
from PIL import Image
from playwright.sync_api import (
    Browser,
    BrowserContext,
    ConsoleMessage,
    Error,
    FilePayload,
    Page,
    Route,
    ViewportSize,
    WebSocketRoute,
    expect,
    sync_playwright,
)

from server.settings import Settings
from tests.server.conftest import LiveServer, WorkerThread, free_port, upload_cycle, wait_for

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
VIEWPORT: ViewportSize = {"width": 1280, "height": 800}
ROOT = Path(__file__).resolve().parents[2]
SCREENSHOTS = Path(os.environ.get("DDTV_SCREENSHOTS") or ROOT / ".test-artifacts" / "screenshots")
"""Where :func:`shoot` writes: an ignored folder, so ``make test`` leaves the tree clean;
``make screenshots`` sets ``DDTV_SCREENSHOTS`` to ``tests/e2e/screenshots``, the committed
pictures the docs show."""
PASSWORD = "e2e-secret-password"
USERS = {"admin": "ada", "operator": "otto", "viewer": "vera"}
HTTP_STATUS_LOG = re.compile(
    r"^Failed to load resource: the server responded with a status of (\d{3})"
)
LOCAL_HOST = "127.0.0.1"
# assertions wait this long: the bench worker, the server and Chromium share a small machine
expect.set_options(timeout=15_000)


# package scope: the server's and worker's websockets (in this process) ping with the
# global `random`, which Hypothesis's tests elsewhere must see untouched while they draw
@pytest.fixture(scope="package")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """The campaign server with one connected simulated bench, ``sim-1``, and one user per
    role (password :data:`PASSWORD`)."""
    tmp = tmp_path_factory.mktemp("e2e")
    settings = Settings(
        data_dir=tmp / "data", port=free_port(), lost_link_s=2.0, rejoin_grace_s=1.0
    )
    live = LiveServer(settings).start()
    worker = WorkerThread(live.ws_url, live.bench_token("sim-1"), "sim-1", tmp / "runs")
    worker.start()
    try:
        wait_for(lambda: live.ctx.hub.links, "the simulated bench worker to connect")
        for role, name in USERS.items():
            r = live.http.post(
                "/api/users",
                headers=live.headers("admin"),
                json={"username": name, "password": PASSWORD, "role": role},
            )
            assert r.status_code == 201, r.text
        yield live
    finally:
        worker.stop()
        live.stop()


@pytest.fixture(scope="package")
def browser() -> Iterator[Browser]:
    if not CHROMIUM.exists():
        pytest.fail(
            f"{CHROMIUM} is missing: the browser tests drive Debian's Chromium "
            "(apt-get install -y chromium); `playwright install` is not used"
        )
    with sync_playwright() as pw:
        chromium = pw.chromium.launch(
            executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True
        )
        try:
            yield chromium
        finally:
            chromium.close()


@dataclass
class Guard:
    """What a browser context did that a test must not allow."""

    outside: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    allowed_statuses: set[int] = field(default_factory=set)

    def watch(self, page: Page) -> None:
        page.on("console", self.on_console)
        page.on("pageerror", self.on_page_error)

    def on_console(self, msg: ConsoleMessage) -> None:
        if msg.type != "error":
            return
        status = HTTP_STATUS_LOG.match(msg.text)
        if status and int(status.group(1)) in self.allowed_statuses:
            return
        self.errors.append(f"console error: {msg.text} ({msg.location.get('url', '')})")

    def on_page_error(self, err: Error) -> None:
        self.errors.append(f"page error: {err.message}\n{err.stack or ''}")

    def on_request(self, route: Route) -> None:
        url = route.request.url
        parts = urlsplit(url)
        if parts.scheme in ("http", "https") and parts.hostname != LOCAL_HOST:
            self.outside.append(url)
            route.abort()
            return
        route.continue_()

    def on_websocket(self, ws: WebSocketRoute) -> None:
        self.outside.append(ws.url)
        ws.close(code=1008, reason="outside address")


class Console:
    """Browser pages on the live server, signed in as a role, each under a :class:`Guard`."""

    def __init__(self, browser: Browser, server: LiveServer) -> None:
        self.browser = browser
        self.server = server
        self.contexts: list[tuple[BrowserContext, Guard]] = []

    @property
    def url(self) -> str:
        return self.server.url

    def context(
        self, role: str | None = "operator", viewport: ViewportSize | None = None
    ) -> tuple[BrowserContext, Guard]:
        guard = Guard()
        ctx = self.browser.new_context(
            viewport=viewport or VIEWPORT,
            base_url=self.url,
            accept_downloads=True,
            locale="en-GB",
            timezone_id="UTC",
        )
        ctx.set_default_timeout(20_000)
        ctx.route("**/*", guard.on_request)
        ctx.route_web_socket(lambda url: urlsplit(url).hostname != LOCAL_HOST, guard.on_websocket)
        ctx.on("page", guard.watch)
        if role is not None:
            r = ctx.request.post(
                "/api/auth/login", data={"username": USERS[role], "password": PASSWORD}
            )
            assert r.status == 200, r.text()
        self.contexts.append((ctx, guard))
        return ctx, guard

    def page(
        self, role: str | None = "operator", viewport: ViewportSize | None = None
    ) -> tuple[Page, Guard]:
        ctx, guard = self.context(role, viewport)
        return ctx.new_page(), guard

    def api(self, role: str = "operator") -> Callable[..., httpx.Response]:
        """``call(method, url, **kw)`` with the role's API token."""

        def call(method: str, url: str, **kw: Any) -> httpx.Response:
            return self.server.http.request(method, url, headers=self.server.headers(role), **kw)

        return call

    def upload_cycle(self, name: str, seconds: float) -> dict[str, Any]:
        """Upload the first ``seconds`` of ``slopes`` as cycle ``name``; on a rerun of the
        test (``tests/conftest.py``) the cycle its first attempt uploaded is taken again."""
        call = self.api("operator")
        r = call("GET", f"/api/cycles/{name}")
        if r.status_code == 200:
            doc: dict[str, Any] = r.json()
            assert doc["duration_s"] == pytest.approx(seconds, abs=0.01), doc
            return doc
        return upload_cycle(lambda url, **kw: call("POST", url, **kw), name, seconds)

    def check(self) -> None:
        problems = []
        for _, guard in self.contexts:
            problems += [f"request to an outside address: {u}" for u in guard.outside]
            problems += guard.errors
        assert not problems, "\n".join(problems)

    def keep_evidence(self, folder: Path) -> None:
        """After a failure: each open page's screenshot and text, for the report."""
        for i, (ctx, guard) in enumerate(self.contexts):
            for j, page in enumerate(ctx.pages):
                stem = folder / f"failed-{i}-{j}"
                page.screenshot(path=f"{stem}.png", full_page=True)
                stem.with_suffix(".txt").write_text(
                    f"{page.url}\n{guard}\n\n{page.locator('body').inner_text()}"
                )
                print(f"evidence of the failure: {stem}.png / .txt")

    def close(self) -> None:
        for ctx, _ in self.contexts:
            ctx.close()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Any:
    report = yield
    if report.when == "call":
        item.stash[CALL_FAILED] = report.failed
    return report


CALL_FAILED = pytest.StashKey[bool]()


@pytest.fixture
def console(
    browser: Browser, server: LiveServer, request: pytest.FixtureRequest, tmp_path: Path
) -> Iterator[Console]:
    c = Console(browser, server)
    try:
        yield c
        if request.node.stash.get(CALL_FAILED, False):
            c.keep_evidence(tmp_path)
        c.check()
    finally:
        c.close()
        end_active_runs(server)


def end_active_runs(server: LiveServer) -> None:
    """Stop (controlled) every run a test left queued or running on the shared bench, and
    wait for their ends: a test that failed mid-run must not leave the next one's run
    queued behind its own."""
    admin = server.headers("admin")
    active = [
        run["id"]
        for state in ("queued", "running")
        for run in server.http.get("/api/runs", params={"state": state}, headers=admin).json()
    ]
    for run_id in active:
        server.http.post(f"/api/runs/{run_id}/stop", headers=admin)

    def ended(run_id: int) -> bool:
        state = server.http.get(f"/api/runs/{run_id}", headers=admin).json()["state"]
        return state not in ("queued", "running")

    for run_id in active:
        wait_for(partial(ended, run_id), f"run {run_id} left by the test to end")


def shoot(page: Page, name: str) -> None:
    """A 1280x800 screenshot ``NAME.png`` in :data:`SCREENSHOTS`, reduced to a palette
    so the committed files stay small."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.wait_for_timeout(300)  # let the last plot redraw finish
    raw = page.screenshot(animations="disabled", caret="hide")
    image = Image.open(io.BytesIO(raw)).convert("RGB")
    image.quantize(colors=96, dither=Image.Dither.NONE).save(
        SCREENSHOTS / f"{name}.png", optimize=True
    )


def csv_file(name: str, data: bytes) -> FilePayload:
    """A file for ``set_input_files`` made in memory."""
    return {"name": name, "mimeType": "text/csv", "buffer": data}


def plot_points(page: Page, selector: str, trace: int = 0) -> int:
    """Points in one trace of a plotly figure, read from the div's ``.data``."""
    count: int = page.evaluate(
        """([sel, i]) => {
            const el = document.querySelector(sel);
            return el && el.data && el.data[i] ? el.data[i].x.length : 0;
        }""",
        [selector, trace],
    )
    return count


RUN_FIGURE = "#plot-run"
"""The run page's figure: Fig. 11's three views and the slope on one time axis."""


FIG11 = ("speed reference", "actual left", "actual right", "load reference", "actual load", "μ")
"""The run figure's traces of the paper's Fig. 11."""


TRACE_POINTS_JS = """([sel, name]) => {
    const el = document.querySelector(sel);
    const trace = el && el.data ? el.data.find((t) => t.name === name) : null;
    return trace ? trace.x.length : -1;
}"""
"""Points in a plotly figure's named trace, -1 when there is no such trace (in the page)."""


def trace_points(page: Page, name: str, selector: str = RUN_FIGURE) -> int:
    """Points in the trace called ``name`` of a plotly figure (-1: no such trace)."""
    count: int = page.evaluate(TRACE_POINTS_JS, [selector, name])
    return count


def wait_points(page: Page, name: str, at_least: int, selector: str = RUN_FIGURE) -> int:
    """Wait until the trace called ``name`` has ``at_least`` points, then its points: after a
    run ends the page shows the report first and draws the stored plots after it."""
    page.wait_for_function(
        f"([sel, name, n]) => ({TRACE_POINTS_JS})([sel, name]) >= n",
        arg=[selector, name, at_least],
    )
    return trace_points(page, name, selector)


def window_samples(page: Page) -> int:
    """Samples in the live page's window (the strip's ``data-points``; the figure shows
    them thinned: min/max per bucket for lines, every n-th for the mu scatter)."""
    return int(page.locator(".strip").get_attribute("data-points") or 0)


def no_horizontal_overflow(page: Page) -> bool:
    wide: bool = page.evaluate(
        "() => document.documentElement.scrollWidth <= window.innerWidth + 1"
    )
    return wide
