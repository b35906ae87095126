"""The browser console's files: ``frontend/`` as static files, plotly.js from the installed
plotly package (nothing from a CDN: bench PCs are often offline), and the page routes."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse, Response
from fastapi.staticfiles import StaticFiles

FRONTEND = Path(__file__).resolve().parents[1] / "frontend"
PAGES = (
    "",
    "runs",
    "runs/{run_id}",
    "profiles",
    "cycles",
    "schedules",
    "benches",
    "benches/{bench_name}",
    "compare",
    "validation",
    "studies",
    "studies/{study_id}",
    "signin-form",
)


def plotly_js() -> Path:
    """``plotly.min.js`` as shipped inside the plotly Python package."""
    return Path(str(resources.files("plotly") / "package_data" / "plotly.min.js"))


def mount_frontend(app: FastAPI) -> None:
    @app.get("/static/vendor/plotly.min.js", include_in_schema=False)
    def _plotly() -> Response:
        return FileResponse(
            plotly_js(), media_type="text/javascript", headers={"Cache-Control": "max-age=86400"}
        )

    if (FRONTEND / "static").is_dir():
        app.mount("/static", StaticFiles(directory=FRONTEND / "static"), name="static")
    index = FRONTEND / "index.html"

    def _page() -> Response:
        if index.is_file():
            return FileResponse(
                index, media_type="text/html", headers={"Cache-Control": "no-cache"}
            )
        return Response(
            "<!doctype html><title>DDTV Bench</title><p>API at <a href='/docs'>/docs</a>",
            media_type="text/html",
        )

    for page in PAGES:
        app.add_api_route(f"/{page}", _page, methods=["GET"], include_in_schema=False)
