"""``ddtv serve``, ``ddtv backup`` and ``ddtv token create``: the campaign server from the
command line."""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
from pathlib import Path
from typing import Any


def _add_database_options(parser: Any) -> None:
    parser.add_argument(
        "--data-dir",
        default=None,
        help="SQLite file, uploads, local bench runs (./data; $DDTV_DATA_DIR)",
    )
    parser.add_argument(
        "--database-url",
        default=None,
        help="sqlite:// or postgresql:// URL ($DDTV_DATABASE_URL; default SQLite in the data dir)",
    )


def add_server_commands(sub: Any) -> None:
    serve = sub.add_parser("serve", help="the campaign server (REST API, websockets, console)")
    serve.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    serve.add_argument("--port", type=int, default=8000, help="port (8000)")
    _add_database_options(serve)
    serve.add_argument(
        "--local-bench",
        metavar="NAME",
        default=None,
        help="also run a simulated bench worker NAME as a child process",
    )
    serve.add_argument(
        "--public-url",
        default=None,
        help="address users reach the server at (for the sign-in link)",
    )
    serve.add_argument(
        "--telemetry-hz", type=float, default=None, help="default browser stream rate (50)"
    )
    serve.add_argument(
        "--secure-cookies",
        action="store_const",
        const=True,
        default=None,
        help="mark the session cookie Secure: behind HTTPS ($DDTV_SECURE_COOKIES)",
    )
    serve.add_argument(
        "--study-scheduler",
        metavar="ADDRESS",
        default=None,
        help="Dask scheduler (tcp://HOST:PORT) the server runs studies on "
        "($DDTV_STUDY_SCHEDULER; default a local cluster of N-1 workers)",
    )
    serve.add_argument("--log-level", default="info", choices=["debug", "info", "warning", "error"])
    serve.set_defaults(func=cmd_serve)

    backup = sub.add_parser(
        "backup", help="copy the server's database to a file (while the server runs)"
    )
    backup.add_argument(
        "--out",
        required=True,
        metavar="FILE",
        help="the copy: an SQLite file, or a pg_dump custom-format archive for PostgreSQL",
    )
    _add_database_options(backup)
    backup.set_defaults(func=cmd_backup)

    token = sub.add_parser("token", help="API tokens")
    actions = token.add_subparsers(dest="action", required=True)
    create = actions.add_parser("create", help="print a new API token")
    create.add_argument("--role", default="viewer", choices=["viewer", "operator", "admin"])
    create.add_argument("--name", default="", help="what the token is for")
    _add_database_options(create)
    create.set_defaults(func=cmd_token_create)


def _settings(args: argparse.Namespace, **more: Any) -> Any:
    from server.settings import settings_from_env

    return settings_from_env(
        data_dir=Path(args.data_dir) if args.data_dir else None,
        database_url=args.database_url,
        **more,
    )


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from controller.data.errors import InputError
    from server.local_bench import ensure_bench
    from server.main import create_app
    from server.studies import SCHEDULER_ENV

    if args.study_scheduler:  # the setting server/studies.py reads
        os.environ[SCHEDULER_ENV] = args.study_scheduler
    settings = _settings(
        args,
        host=args.host,
        port=args.port,
        local_bench=args.local_bench,
        public_url=args.public_url,
        telemetry_hz=args.telemetry_hz,
        secure_cookies=args.secure_cookies,
    )
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    app = create_app(settings)
    ctx = app.state.ctx
    ctx.prepare()  # migrate and seed now, so the sign-in link is printed before serving
    try:
        for name, secret in settings.bench_tokens.items():
            # again at startup (idempotent); here a refused secret is a plain error message
            ensure_bench(ctx.sessions, name, False, secret)
    except InputError:
        ctx.engine.dispose()
        raise
    url = ctx.signin_url
    print(
        f"DDTV Bench server on {settings.base_url} (database {_safe(settings.sqlalchemy_url)})",
        flush=True,
    )
    if url:
        print(f"First start: sign in as admin with this one-time link:\n    {url}", flush=True)
    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        ws_per_message_deflate=False,
        log_level=args.log_level,
        ws_max_size=16 * 2**20,
    )
    # uvicorn re-raises the Ctrl-C it handled, after its shutdown
    with contextlib.suppress(KeyboardInterrupt):
        uvicorn.Server(config).run()
    return 0


def cmd_backup(args: argparse.Namespace) -> int:
    from server.backup import BackupError, backup

    settings = _settings(args)
    out = Path(args.out)
    try:
        backup(settings.sqlalchemy_url, out)
    except BackupError as err:
        print(f"ddtv: error: {err}", file=sys.stderr)
        return 1
    print(f"backed up {_safe(settings.sqlalchemy_url)} to {out}")
    return 0


def _safe(url: str) -> str:
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)


def cmd_token_create(args: argparse.Namespace) -> int:
    from server.auth import new_token
    from server.db.base import make_engine, make_sessionmaker, transaction
    from server.db.migrate import upgrade

    settings = _settings(args)
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    engine = make_engine(settings.sqlalchemy_url)
    upgrade(engine)
    with transaction(make_sessionmaker(engine)) as db:
        secret, _ = new_token(db, "api", args.role, name=args.name or "ddtv token create")
    engine.dispose()
    print(secret)
    return 0
