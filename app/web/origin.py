"""The Origin check: does a browser's request come from this app? One rule, `same_origin`, asked twice.

The rule: an origin (`scheme://host[:port]`) is this app's when it is listed in `allowed_origins` (a proxy's
public origin: TREASUREHUNT_ALLOWED_ORIGINS) or its scheme, host and port are those the request was sent
to: the `Host` header's host and port, and the request's scheme (ws is http, wss https; a missing port is
the scheme's default). The request's scheme is the connection's, or the proxy's `X-Forwarded-Proto` when
uvicorn trusts the peer's forwarded headers (its `--forwarded-allow-ips`, 127.0.0.1 by default: nginx on
the same host, tools/nginx.py, sends it); an untrusted client's `X-Forwarded-Proto` changes nothing. So
`https://host:8000` is refused on `http://host:8000`: another origin, whose page may run other code.

| asked by | for | the origin (none: let through) |
|---|---|---|
| `refuse_cross_origin` | every websocket: a run's status, a participant's hunt, the viser relay | `Origin` |
| `SameOriginWrites` | state-changing requests authenticated by a cookie, `POST /admin/login`, | `Origin`, |
|  | a participant's `enter` | else `Referer`'s |

A request without either header is not a browser's, and carries no victim's cookies.

Why: neither FastAPI nor viser checks a websocket's `Origin`, so a page on another site could open one with
the user's cookies; a refused websocket is closed before it is accepted (the browser sees the handshake
fail, HTTP 403). The cookies' SameSite=Strict is per site, not per origin: a page on another port of this
host, or on a sibling subdomain, still sends them. So `SameOriginWrites` (a middleware) refuses (403) every
state-changing request (not GET/HEAD/OPTIONS) that carries one of this app's cookies and no `Authorization`
header, and every `POST /admin/login` and participant `enter` (they set a cookie: a forged one would log
the victim in as someone else), unless its origin is this app's; a bearer token is not ambient, so a
request carrying one is not checked.
"""

from __future__ import annotations

from collections.abc import Sequence
from urllib.parse import urlsplit

from fastapi import WebSocket
from starlette.requests import HTTPConnection
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

from app.web.auth import APP_COOKIE_PREFIX

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
CROSS_ORIGIN_CLOSE = 4403  # the close code of a refused websocket


DEFAULT_PORTS = {"http": 80, "https": 443}
WEB_SCHEMES = {"http": "http", "ws": "http", "https": "https", "wss": "https"}  # a socket's origin is http(s)


def _origin_triple(scheme: str, netloc: str) -> tuple[str, str, int] | None:
    """(scheme, host, port) with the scheme's default port filled in; None if it is no web origin."""
    web = WEB_SCHEMES.get(scheme.lower())
    if web is None or not netloc or "@" in netloc:
        return None
    try:
        parts = urlsplit(f"{web}://{netloc}")
        host, port = parts.hostname, parts.port
    except ValueError:  # a port that is not a number, or out of range
        return None
    if not host:
        return None
    return web, host, DEFAULT_PORTS[web] if port is None else port


def same_origin(origin: str, host: str | None, allowed_origins: Sequence[str], scheme: str = "http") -> bool:
    """Whether `origin` is this app's, for a request sent to `host` over `scheme` (the ASGI scope's:
    http, https, ws or wss) (module docstring: the rule)."""
    if origin in allowed_origins:
        return True
    if host is None:
        return False
    parts = urlsplit(origin)
    theirs = _origin_triple(parts.scheme, parts.netloc)
    return theirs is not None and theirs == _origin_triple(scheme, host)


async def refuse_cross_origin(websocket: WebSocket, allowed_origins: Sequence[str]) -> bool:
    """Close a websocket whose Origin is not this app's, before accepting it; True if it was refused."""
    origin = websocket.headers.get("origin")
    host = websocket.headers.get("host")
    if origin is None or same_origin(origin, host, allowed_origins, websocket.scope.get("scheme", "ws")):
        return False
    await websocket.close(code=CROSS_ORIGIN_CLOSE, reason="cross-origin websocket refused")
    return True


def _is_login(path: str) -> bool:
    # the forms that set a cookie: a forged one would log the victim in as someone else (login CSRF)
    parts = path.split("/")
    return path == "/admin/login" or (
        len(parts) == 5 and parts[:3] == ["", "api", "study"] and parts[4] == "enter"
    )


class SameOriginWrites:
    """Refuses cross-origin state-changing requests authenticated by an ambient cookie (module docstring)."""

    def __init__(self, app: ASGIApp, allowed_origins: Sequence[str]) -> None:
        self.app = app
        self.allowed_origins = allowed_origins

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in SAFE_METHODS:
            await self.app(scope, receive, send)
            return
        conn = HTTPConnection(scope)
        by_cookie = "authorization" not in conn.headers and any(
            name.startswith(APP_COOKIE_PREFIX) for name in conn.cookies
        )
        if by_cookie or _is_login(scope["path"]):
            refused = self._refused(conn)
            if refused is not None:
                await JSONResponse({"detail": refused}, status_code=403)(scope, receive, send)
                return
        await self.app(scope, receive, send)

    def _refused(self, conn: HTTPConnection) -> str | None:
        origin = conn.headers.get("origin")
        if origin is None and (referer := conn.headers.get("referer")) is not None:
            parts = urlsplit(referer)
            origin = f"{parts.scheme}://{parts.netloc}" if parts.netloc else "null"
        host = conn.headers.get("host")
        scheme = conn.scope.get("scheme", "http")
        if origin is None or same_origin(origin, host, self.allowed_origins, scheme):
            return None
        return (
            f"cross-origin request refused: it comes from {origin[:100]!r}, not from this site "
            f"({scheme}://{host}); "
            "behind a proxy that rewrites Host, list the public origin in TREASUREHUNT_ALLOWED_ORIGINS"
        )
