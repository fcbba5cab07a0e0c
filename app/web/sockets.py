"""At most `Settings.websockets_per_client` websockets open at once from one client address (the address
the server sees: behind a proxy uvicorn trusts, the forwarded one), over every websocket route of the app.

Why: a websocket that is never read keeps the server writing into it until its buffers fill, and each
costs the event loop and the viser servers something at every frame. 50 never-reading observers of a run
left a reading observer's frames steady; 200 from one client gapped them 2.3 s. A participant's page
opens two (the hunt and its view), an experimenter's /watch two (the run's status, its view), so the
default, 64, lets 32 participants share one address (a lab behind one NAT) while one client cannot open
hundreds. An extra socket is refused at its handshake (HTTP 403; no frame is sent to it) before any route
sees it, and counted free again when it closes.
"""

from __future__ import annotations

from collections import Counter

from starlette.types import ASGIApp, Receive, Scope, Send


class SocketLimit:
    """ASGI middleware: the per-client websocket limit (module docstring)."""

    def __init__(self, app: ASGIApp, *, per_client: int) -> None:
        self.app = app
        self.per_client = per_client
        # this app's open sockets per client address (touched on the event loop only, between awaits)
        self._open: Counter[str] = Counter()

    def open_sockets(self, client: str) -> int:
        return self._open[client]

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "websocket":
            await self.app(scope, receive, send)
            return
        client = (scope.get("client") or ("unknown", 0))[0]
        admitted = self._open[client] < self.per_client
        if admitted:
            self._open[client] += 1
        if not admitted:
            message = await receive()  # the handshake's websocket.connect: answered with a refusal
            if message["type"] == "websocket.connect":
                await send({"type": "websocket.close", "code": 1008, "reason": "too many sockets"})
            return
        try:
            await self.app(scope, receive, send)
        finally:
            self._open[client] -= 1
            if not self._open[client]:
                del self._open[client]
