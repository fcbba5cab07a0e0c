"""No browser or proxy keeps an API answer: `NoStore` (a middleware) sets `Cache-Control: no-store` on every
HTTP response under `/api/`.

Why: an API answer is one person's state at one moment (their step, whether they entered, a trial on
screen, an export). Without the header a browser may answer a request from its cache: after Back and
Forward the participant's page read a stale `GET /api/study/{id}` (`entered: false`) and showed consent
again to someone who had agreed. `no-store` also keeps exports and participants' data out of the browser's
disk cache and out of shared proxies. A route that sets its own Cache-Control keeps it.
"""

from __future__ import annotations

from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

API_PREFIX = "/api/"
NO_STORE = "no-store"


class NoStore:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not scope["path"].startswith(API_PREFIX):
            await self.app(scope, receive, send)
            return

        async def send_no_store(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                if "cache-control" not in headers:
                    headers["cache-control"] = NO_STORE
            await send(message)

        await self.app(scope, receive, send_no_store)
