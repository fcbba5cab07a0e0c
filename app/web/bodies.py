"""Every request body is bounded before it is read: a limit per route, checked by `BodyLimit` (a middleware)
against the declared `Content-Length` before the app reads a byte, and against the bytes as they stream in
(a chunked body has no length), so that no route parses, holds or echoes more than its limit.

| route | limit |
|---|---|
| `POST /api/sessions/import` | the import cap (`Settings.max_import_bytes`: 50 × max_upload_bytes) |
|  | + `MULTIPART_OVERHEAD_BYTES` |
| `POST /api/uploads/scenario`, `/api/uploads/params`, `POST /api/studies` | max_upload_bytes + the same |
| every other route | `JSON_BODY_BYTES` (64 KiB): each JSON body the app takes is a few hundred bytes (the |
|  | longest, a debrief's 4000-character comment, under 24 KiB), and parsing 64 KiB on the event loop takes |
|  | well under a millisecond, so a body never stalls the participants' frames |

A body over its route's limit gets 413 `{"detail": ...}` naming the limit and the route (its template, never
the request's bytes), with `Connection: close`: the rest of the body is not read. tools/nginx.py's
`client_max_body_size` is `largest_body_bytes` (the app's largest limit), so nginx passes every body the app
takes and refuses the rest itself.
"""

from __future__ import annotations

import re

from starlette.datastructures import Headers
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.web.settings import Settings

JSON_BODY_BYTES = 64 * 1024
MULTIPART_OVERHEAD_BYTES = 64 * 1024  # a form's other fields, its boundaries and part headers


def upload_limits(settings: Settings) -> dict[tuple[str, str], int]:
    """(method, path) of each route that takes a file, and its body limit in bytes."""
    upload = settings.max_upload_bytes + MULTIPART_OVERHEAD_BYTES
    return {
        ("POST", "/api/sessions/import"): settings.max_import_bytes + MULTIPART_OVERHEAD_BYTES,
        ("POST", "/api/uploads/scenario"): upload,
        ("POST", "/api/uploads/params"): upload,
        ("POST", "/api/studies"): upload,
    }


def body_limit_bytes(settings: Settings, method: str, path: str) -> int:
    return upload_limits(settings).get((method, path), JSON_BODY_BYTES)


def largest_body_bytes(settings: Settings) -> int:
    """The largest body any route takes: the proxy's limit (tools/nginx.py)."""
    return max(JSON_BODY_BYTES, *upload_limits(settings).values())


def _route_name(scope: Scope) -> str:
    """The route as its template (`POST /api/study/{study_id}/enter`) from the app's OpenAPI paths; a route
    the schema leaves out by its path, cut to 100 characters."""
    method, path = scope["method"], scope["path"]
    openapi = getattr(scope.get("app"), "openapi", None)
    paths = openapi().get("paths", {}) if callable(openapi) else {}
    for template, operations in paths.items():
        pattern = re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(template))
        if method.lower() in operations and re.fullmatch(pattern, path):
            return f"{method} {template}"
    return f"{method} {path[:100]}"


class BodyLimit:
    """Refuses (413) a request body over its route's limit (module docstring), before the app reads it."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.limits = upload_limits(settings)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.limits.get((scope["method"], scope["path"]), JSON_BODY_BYTES)
        declared = Headers(scope=scope).get("content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await _refuse(scope, send, limit, f"a body of {int(declared)} bytes")
            return
        received = 0
        refused = started = False

        async def bounded_receive() -> Message:
            nonlocal received, refused
            if refused:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    # the app stops reading (a disconnect); the 413 is the response, unless one has begun
                    refused = True
                    if not started:
                        await _refuse(scope, send, limit, f"a streamed body of more than {limit} bytes")
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if refused and not started:
                return  # the 413 was sent: what the app makes of the cut body is not
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        await self.app(scope, bounded_receive, guarded_send)


async def _refuse(scope: Scope, send: Send, limit: int, what: str) -> None:
    detail = f"request body too large: {what}; {_route_name(scope)} takes at most {limit} bytes"
    response = JSONResponse({"detail": detail}, status_code=413, headers={"Connection": "close"})
    await response(scope, _no_body, send)


async def _no_body() -> Message:
    return {"type": "http.disconnect"}
