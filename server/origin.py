"""The Origin check: a browser's write or websocket from another site's page is refused.

The session cookie is SameSite=Strict, which keeps it off requests from other *sites*; a
page of another origin on the same site (another port of the lab host, a sibling host
name) still gets it sent. So a write (POST, PUT, PATCH, DELETE) or a websocket handshake
that carries an ``Origin`` header other than the server's own is refused, unless it is
authenticated by ``Authorization: Bearer`` (a script's token, which no page of another
origin holds; the cookie is then not looked at). The server's own origin is the scheme and
``Host`` of the request (what the browser used to reach it) or that of ``public_url``
(behind a TLS proxy, the address users reach). A request without ``Origin`` (not a
browser's, or a same-origin GET) passes. Sign-in is checked too (no other site may sign a
browser in, to an account of its choosing). Refused: HTTP 403 with a ``detail``, a
websocket closed with code 1008 before it is accepted.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from starlette.datastructures import Headers
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

WRITE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
WS_POLICY_VIOLATION = 1008
_DEFAULT_PORTS = {"http": 80, "https": 443}
_HTTP_SCHEME = {"http": "http", "https": "https", "ws": "http", "wss": "https"}

Origin = tuple[str, str, int]
"""(scheme, host, port), lower case, the port explicit."""


def parse_origin(text: str) -> Origin | None:
    """``scheme://host[:port]`` as an :data:`Origin`; None for anything else (``null``)."""
    try:
        parts = urlsplit(text.strip())
        port = parts.port
    except ValueError:
        return None
    scheme = parts.scheme.lower()
    if scheme not in _DEFAULT_PORTS or not parts.hostname:
        return None
    return scheme, parts.hostname.lower(), port or _DEFAULT_PORTS[scheme]


def origin_text(origin: Origin) -> str:
    scheme, host, port = origin
    shown = f"[{host}]" if ":" in host else host
    return f"{scheme}://{shown}" + ("" if port == _DEFAULT_PORTS[scheme] else f":{port}")


class OriginCheck:
    """ASGI middleware: the Origin rule above, for http and websocket scopes.

    ``public_url``: the address users reach the server at (``Settings.public_url``), also
    accepted as the server's own origin.
    """

    def __init__(self, app: ASGIApp, public_url: str | None = None) -> None:
        self.app = app
        self.public = parse_origin(public_url) if public_url else None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        checked = scope["type"] == "websocket" or (
            scope["type"] == "http" and scope["method"] in WRITE_METHODS
        )
        if checked:
            origin = self._foreign_origin(scope)
            if origin is not None:
                await self._refuse(scope, receive, send, origin)
                return
        await self.app(scope, receive, send)

    def _foreign_origin(self, scope: Scope) -> str | None:
        """The request's Origin if the rule refuses it, else None."""
        headers = Headers(scope=scope)
        origin = headers.get("origin")
        if origin is None or _has_bearer(headers.get("authorization")):
            return None
        parsed = parse_origin(origin)
        if parsed is not None and parsed in (self._own(scope, headers), self.public):
            return None
        return origin

    def _own(self, scope: Scope, headers: Headers) -> Origin | None:
        scheme = _HTTP_SCHEME.get(scope.get("scheme", "http"), "http")
        host = headers.get("host")
        if host is None and scope.get("server"):
            name, port = scope["server"]
            host = f"{name}:{port}"
        return parse_origin(f"{scheme}://{host}") if host else None

    async def _refuse(self, scope: Scope, receive: Receive, send: Send, origin: str) -> None:
        if scope["type"] == "websocket":
            await receive()  # websocket.connect: the handshake is then refused (HTTP 403)
            reason = "Origin check: not this server's origin"
            await send({"type": "websocket.close", "code": WS_POLICY_VIOLATION, "reason": reason})
            return
        own = self._own(scope, Headers(scope=scope))
        shown = origin_text(own) if own is not None else "unknown"
        detail = (
            f"Origin check: Origin {origin[:200]!r} is not this server's origin ({shown}); "
            "a browser's write must come from the server's own pages (a script sends its "
            "token in Authorization: Bearer)"
        )
        await JSONResponse({"detail": detail}, status_code=403)(scope, receive, send)


def _has_bearer(header: str | None) -> bool:
    scheme, _, value = (header or "").partition(" ")
    return scheme.lower() == "bearer" and bool(value.strip())
