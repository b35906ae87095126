"""``ddtv backup``: a consistent copy of the server's database, taken while it runs.

SQLite: the online backup API copies the database as of one read transaction (in WAL mode
the server's writers go on meanwhile) into a single file that SQLite opens as it is.
PostgreSQL: ``pg_dump --format=custom``, restored with ``pg_restore`` (docs/operations.md).
Either way the copy is written beside ``out`` first and renamed into place when complete,
so ``out`` is never a half-written backup.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
from pathlib import Path

from sqlalchemy.engine import make_url

from controller.data.errors import InputError

SQLITE_BUSY_TIMEOUT_S = 30.0
"""How long the copy waits for a lock the server holds (a checkpoint, a migration)."""


class BackupError(RuntimeError):
    """The backup could not be made (``pg_dump`` missing or failing); nothing was written."""


def backup(url: str, out: Path) -> None:
    """Copy the database at the SQLAlchemy ``url`` to the file ``out``."""
    if not out.parent.is_dir():
        raise InputError("command line", "--out", f"directory {out.parent} does not exist")
    if out.is_dir():
        raise InputError("command line", "--out", f"{out} is a directory: give a file name")
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite":
        backup_sqlite(Path(parsed.database or ""), out)
    else:
        backup_postgresql(url, out)


def backup_sqlite(database: Path, out: Path) -> None:
    if not database.is_file():
        raise InputError("command line", "--data-dir", f"there is no database at {database}")
    if out.exists() and out.resolve() == database.resolve():
        raise InputError("command line", "--out", "is the database itself: give another file")
    partial = _partial(out)
    source = sqlite3.connect(database, timeout=SQLITE_BUSY_TIMEOUT_S)
    try:
        copy = sqlite3.connect(partial)
        try:
            # one step (pages=-1): a copy in steps starts again whenever the server writes
            source.backup(copy)
            copy.execute("PRAGMA journal_mode=DELETE")  # one file, no -wal beside it
        finally:
            copy.close()
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    finally:
        source.close()
    os.replace(partial, out)


def backup_postgresql(url: str, out: Path) -> None:
    """``pg_dump`` of ``url`` in its custom format. The password goes to pg_dump in its
    environment (``PGPASSWORD``), not on its command line, where ``ps`` would show it."""
    pg_dump = shutil.which("pg_dump")
    if pg_dump is None:
        raise BackupError(
            "pg_dump is not on PATH: install the PostgreSQL client programs (Debian and "
            "Ubuntu: apt install postgresql-client), of the server's major version or newer"
        )
    parsed = make_url(url)
    env = dict(os.environ)
    if parsed.password is not None:
        env["PGPASSWORD"] = str(parsed.password)
    dsn = parsed.set(drivername="postgresql", password=None).render_as_string(hide_password=False)
    partial = _partial(out)
    argv = [pg_dump, "--format=custom", "--file", str(partial), "--dbname", dsn]
    try:
        done = subprocess.run(argv, env=env, capture_output=True, text=True, check=False)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    if done.returncode != 0:
        partial.unlink(missing_ok=True)
        raise BackupError(f"pg_dump failed (exit {done.returncode}): {done.stderr.strip()}")
    os.replace(partial, out)


def _partial(out: Path) -> Path:
    partial = out.with_name(f".{out.name}.partial")
    partial.unlink(missing_ok=True)
    return partial
