"""Sticky routing behind a proxy: each response names the app instance that answered, in a cookie.

With several app instances behind nginx (docs/app.md, "Several app instances"), a participant's hunt runs
in one instance (`progress["running_worker"]`), and their viser socket, their hunt socket and their key
messages must reach that instance. `InstanceCookie` (a middleware) sets `th_instance=<worker_id>` on every
HTTP response whose request did not carry exactly that value; nginx maps the cookie to an upstream whose
other instances are `backup` servers. So a participant stays on the instance that answered them first,
and when it dies nginx sends them to another, whose first response pins them to itself.

The cookie is not a credential (it names a process, like a load balancer's), so it is SameSite=Lax: a
participant arriving from a recruitment site by a link carries it on that first page load (Strict would
not, and would send them to any instance). It lives as long as the participant's study cookie, so a
browser restarted mid-study comes back to the same instance. Without a worker id (one instance) there is
no cookie at all.
"""

from __future__ import annotations

from http.cookies import SimpleCookie

from starlette.datastructures import MutableHeaders
from starlette.requests import HTTPConnection
from starlette.types import ASGIApp, Message, Receive, Scope, Send

INSTANCE_COOKIE = "th_instance"
INSTANCE_COOKIE_MAX_AGE_S = 60 * 60 * 24 * 30  # as the participant's study cookie (app.web.study)


def instance_cookie(worker_id: str, *, secure: bool) -> str:
    """The Set-Cookie value that pins a client to `worker_id`."""
    cookie: SimpleCookie = SimpleCookie()
    cookie[INSTANCE_COOKIE] = worker_id
    morsel = cookie[INSTANCE_COOKIE]
    morsel["path"] = "/"
    morsel["max-age"] = INSTANCE_COOKIE_MAX_AGE_S
    morsel["samesite"] = "Lax"
    morsel["httponly"] = True
    if secure:
        morsel["secure"] = True
    return morsel.OutputString()


class InstanceCookie:
    """Pins the client to this instance (module docstring); does nothing when `worker_id` is empty."""

    def __init__(self, app: ASGIApp, worker_id: str) -> None:
        self.app = app
        self.worker_id = worker_id

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not self.worker_id:
            await self.app(scope, receive, send)
            return
        if HTTPConnection(scope).cookies.get(INSTANCE_COOKIE) == self.worker_id:
            await self.app(scope, receive, send)
            return
        # behind nginx, uvicorn takes the scheme from X-Forwarded-Proto (its proxy headers)
        value = instance_cookie(self.worker_id, secure=scope.get("scheme") == "https")

        async def send_pinned(message: Message) -> None:
            if message["type"] == "http.response.start":
                MutableHeaders(scope=message).append("set-cookie", value)
            await send(message)

        await self.app(scope, receive, send_pinned)
