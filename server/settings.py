"""The server's settings: one typed object, read from ``DDTV_*`` environment variables and
the ``ddtv serve`` options, that refuses unsafe or impossible values."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from controller.data.errors import from_validation_error
from server.throttle import SigninLimits

MIN_BENCH_SECRET_CHARS = 32
"""A pre-shared bench secret's shortest length: about 190 bits as random URL-safe text."""
MAX_BENCH_SECRET_CHARS = 200
"""The longest secret a token lookup accepts (``server.auth.find_token``)."""
BENCH_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
"""A bench name, as ``POST /api/benches`` accepts it."""


class Settings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    data_dir: Path = Path("data")
    """Where the SQLite file, uploaded files and the local bench's run files live."""
    database_url: str | None = None
    """SQLAlchemy URL; None: SQLite at ``<data_dir>/ddtv.sqlite3`` (WAL mode)."""
    host: str = "127.0.0.1"
    port: Annotated[int, Field(ge=0, le=65535)] = 8000
    public_url: str | None = None
    """The address users reach the server at (for the printed sign-in link); default
    ``http://<host>:<port>``."""
    telemetry_hz: Annotated[float, Field(gt=0, le=500)] = 50.0
    """Default rate of the decimated stream to browsers (samples per second)."""
    client_queue: Annotated[int, Field(ge=2, le=10_000)] = 64
    """Messages waiting per browser before it is decimated further."""
    client_stall_s: Annotated[float, Field(gt=0)] = 10.0
    """A browser whose queue stayed full this long is dropped."""
    chunk_rows: Annotated[int, Field(ge=1, le=100_000)] = 1000
    """Telemetry rows gathered before they are stored (and acknowledged) as one chunk."""
    chunk_flush_s: Annotated[float, Field(gt=0, le=60)] = 1.0
    """Longest time received rows wait before they are stored."""
    lost_link_s: Annotated[float, Field(gt=0)] = 10.0
    """A running run whose bench has been away this long ends aborted, reason lost link."""
    rejoin_grace_s: Annotated[float, Field(gt=0)] = 5.0
    """After a bench reconnects without the run, how long it may take to deliver its end."""
    session_hours: Annotated[float, Field(gt=0, le=24 * 30)] = 12.0
    signin_link_hours: Annotated[float, Field(gt=0, le=24 * 7)] = 24.0
    secure_cookies: bool = False
    """Mark cookies Secure (set this when the server is behind HTTPS)."""
    local_bench: str | None = None
    """Name of a simulated bench worker the server starts as its own process (``make serve``)."""
    bench_tokens: dict[str, str] = Field(default_factory=dict)
    """Benches registered at start with a pre-shared token, ``{name: token}`` (from
    ``DDTV_BENCHES="sim-1=TOKEN,rig-2=TOKEN"``: how docker-compose pairs its worker); each
    token at least ``MIN_BENCH_SECRET_CHARS`` long and of one bench only."""
    signin_limits: SigninLimits = Field(default_factory=SigninLimits)
    """Sign-in throttling (``server.throttle``; its defaults are the production limits)."""

    @field_validator("bench_tokens")
    @classmethod
    def _bench_secrets(cls, value: dict[str, str]) -> dict[str, str]:
        owner: dict[str, str] = {}
        for name, secret in value.items():
            if not BENCH_NAME.fullmatch(name):
                raise ValueError(
                    f"bench name {name!r} must be letters, digits, '.', '_' or '-' "
                    "(DDTV_BENCHES=NAME=SECRET,...)"
                )
            if not MIN_BENCH_SECRET_CHARS <= len(secret) <= MAX_BENCH_SECRET_CHARS:
                raise ValueError(
                    f"the secret of bench {name!r} has {len(secret)} characters; it must "
                    f"have {MIN_BENCH_SECRET_CHARS} to {MAX_BENCH_SECRET_CHARS}"
                )
            if secret in owner:
                raise ValueError(
                    f"benches {owner[secret]!r} and {name!r} have the same secret; "
                    "give each bench its own"
                )
            owner[secret] = name
        return value

    @field_validator("database_url")
    @classmethod
    def _known_database(cls, value: str | None) -> str | None:
        if value is None or value == "":
            return None
        if not value.startswith(("sqlite", "postgresql")):
            raise ValueError("must be a sqlite:// or postgresql:// URL")
        return value

    @property
    def sqlalchemy_url(self) -> str:
        if self.database_url is not None:
            url = self.database_url
            if url.startswith("postgresql://"):
                url = "postgresql+psycopg://" + url[len("postgresql://") :]
            return url
        return f"sqlite:///{(self.data_dir / 'ddtv.sqlite3').resolve()}"

    @property
    def base_url(self) -> str:
        return self.public_url or f"http://{self.host}:{self.port}"


def settings_from_env(**overrides: Any) -> Settings:
    """Settings from ``DDTV_DATA_DIR``, ``DDTV_DATABASE_URL``, ``DDTV_PUBLIC_URL``,
    ``DDTV_TELEMETRY_HZ``, ``DDTV_LOST_LINK_S`` and ``DDTV_SECURE_COOKIES``, then
    ``overrides`` (None values are ignored); :class:`InputError` names a bad one."""
    env = {
        "data_dir": os.environ.get("DDTV_DATA_DIR"),
        "database_url": os.environ.get("DDTV_DATABASE_URL"),
        "public_url": os.environ.get("DDTV_PUBLIC_URL"),
        "telemetry_hz": os.environ.get("DDTV_TELEMETRY_HZ"),
        "lost_link_s": os.environ.get("DDTV_LOST_LINK_S"),
        "secure_cookies": os.environ.get("DDTV_SECURE_COOKIES"),
    }
    doc: dict[str, Any] = {k: v for k, v in env.items() if v not in (None, "")}
    benches = os.environ.get("DDTV_BENCHES", "").strip()
    if benches:
        pairs = [item.partition("=") for item in benches.split(",") if item.strip()]
        doc["bench_tokens"] = {name.strip(): token.strip() for name, _, token in pairs}
    doc.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return Settings.model_validate(doc)
    except ValidationError as exc:
        raise from_validation_error("settings", exc) from None
