"""The headless viser client itself: :class:`ViserProbe` (async), :class:`SyncViserProbe` / ``open_probe``
(its event loop in a daemon thread) and ``probe_scene`` (connect, wait, disconnect)."""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import threading
import time
from collections.abc import AsyncIterator, Callable, Mapping, Sequence
from typing import Any

import numpy as np
import websockets.exceptions
from websockets.asyncio.client import ClientConnection
from websockets.asyncio.client import connect as ws_connect

from testkit.viser_probe.camera import DEFAULT_CAMERA, CameraSpec, camera_message
from testkit.viser_probe.scene import ProbeState
from testkit.viser_probe.wire import VISER_SUBPROTOCOL, ProbeDecodeError, encode_client_message


class ProbeClosedError(ConnectionError):
    """The websocket closed while something was being waited for."""


Predicate = Callable[[ProbeState], Any]


def _describe(predicate: Predicate, description: str | None) -> str:
    if description:
        return description
    name = getattr(predicate, "__name__", None)
    if name and name != "<lambda>":
        return name
    return repr(predicate)


class ViserProbe:
    """A connected headless viser client. Use :meth:`connect`; attribute reads such as ``probe.nodes``,
    ``probe.messages``, ``probe.raw_bytes``, ``probe.find_strings`` are forwarded to ``probe.state``."""

    def __init__(self, ws: ClientConnection, url: str) -> None:
        self.ws = ws
        self.url = url
        self.state = ProbeState()
        self._changed = asyncio.Event()
        self._reader: asyncio.Task[None] | None = None

    def __getattr__(self, name: str) -> Any:
        # Only called for attributes not found on the probe itself.
        if name.startswith("__") or name in ("state", "ws", "url"):
            raise AttributeError(name)
        return getattr(self.state, name)

    @classmethod
    @contextlib.asynccontextmanager
    async def connect(
        cls,
        url: str,
        *,
        subprotocol: str | None = None,
        origin: str | None = None,
        extra_headers: Mapping[str, str] | None = None,
        initial_camera: CameraSpec | None = DEFAULT_CAMERA,
        open_timeout_s: float = 10.0,
        proxy: str | None = None,
    ) -> AsyncIterator[ViserProbe]:
        """Connect to ``url``. ``subprotocol`` defaults to ``viser-v<installed viser version>``; pass
        ``""`` to offer none. ``initial_camera`` is sent right after the socket opens, as the browser
        does (``None``: send nothing, so viser never registers this connection as a client). ``proxy``
        is passed to websockets (default: connect directly, ignoring proxy environment variables)."""
        if subprotocol is None:
            subprotocol = VISER_SUBPROTOCOL
        ws = await ws_connect(
            url,
            subprotocols=[subprotocol] if subprotocol else None,  # type: ignore[list-item]
            origin=origin,  # type: ignore[arg-type]
            additional_headers=dict(extra_headers) if extra_headers else None,
            max_size=None,
            open_timeout=open_timeout_s,
            proxy=proxy,
        )
        probe = cls(ws, url)
        probe._reader = asyncio.create_task(probe._read_loop())
        try:
            if initial_camera is not None:
                with contextlib.suppress(websockets.exceptions.ConnectionClosed):
                    await probe.send_camera(
                        initial_camera.position,
                        initial_camera.look_at,
                        initial_camera.up,
                        initial_camera.fov,
                        initial_camera.aspect,
                        image_height=initial_camera.image_height,
                        near=initial_camera.near,
                        far=initial_camera.far,
                    )
            yield probe
        finally:
            await probe.close()

    async def _read_loop(self) -> None:
        state = self.state
        try:
            async for frame in self.ws:
                t = time.perf_counter()
                try:
                    if isinstance(frame, str):
                        raise ProbeDecodeError(f"unexpected text frame: {frame[:200]!r}")
                    state.ingest(frame, t)
                except Exception as e:  # keep reading; wait_for reports it
                    state.decode_errors.append(e)
                self._changed.set()
        except websockets.exceptions.ConnectionClosed:
            pass
        finally:
            state.closed = True
            state.close_code = self.ws.close_code
            state.close_reason = self.ws.close_reason
            self._changed.set()

    async def close(self) -> None:
        await self.ws.close()
        if self._reader is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await self._reader

    async def wait_closed(self, timeout_s: float = 5.0) -> ProbeState:
        """Wait until the server closes the connection (e.g. after a refused subprotocol)."""
        try:
            await asyncio.wait_for(asyncio.shield(self._reader), timeout_s)  # type: ignore[arg-type]
        except TimeoutError:
            raise TimeoutError(f"connection still open after {timeout_s}s\n{self.state.summary()}") from None
        return self.state

    async def send(self, message: Mapping[str, Any]) -> None:
        """Send a client -> server message dict (``{"type": "...", **fields}``)."""
        await self.ws.send(encode_client_message(message))
        self.state.sent.append({**message, "_t": time.perf_counter()})

    async def send_camera(
        self,
        position: Sequence[float],
        look_at: Sequence[float],
        up: Sequence[float] = (0.0, 0.0, 1.0),
        fov: float = DEFAULT_CAMERA.fov,
        aspect: float = DEFAULT_CAMERA.aspect,
        *,
        image_height: int = DEFAULT_CAMERA.image_height,
        near: float = DEFAULT_CAMERA.near,
        far: float = DEFAULT_CAMERA.far,
    ) -> dict[str, Any]:
        """Report a camera pose exactly as the browser does (fov: vertical, radians). Returns the message."""
        msg = camera_message(
            position, look_at, up, fov, aspect, image_height=image_height, near=near, far=far
        )
        await self.send(msg)
        return msg

    async def wait_for(
        self, predicate: Predicate, timeout_s: float = 5.0, *, description: str | None = None
    ) -> Any:
        """Re-evaluate ``predicate(state)`` after every received frame until it is truthy; return its value.

        A ``LookupError`` from the predicate counts as "not yet". Raises ``TimeoutError`` (with what was
        awaited and a summary of what arrived), :class:`ProbeClosedError` if the connection closes first,
        and :class:`ProbeDecodeError` if a frame failed to decode."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        last_error: BaseException | None = None
        while True:
            self._changed.clear()
            if self.state.decode_errors:
                raise ProbeDecodeError(f"a frame failed to decode: {self.state.decode_errors[0]!r}")
            try:
                result = predicate(self.state)
            except LookupError as e:
                result, last_error = None, e
            if _truthy(result):
                return result
            what = _describe(predicate, description)
            if self.state.closed:
                raise ProbeClosedError(f"connection closed while waiting for {what}\n{self.state.summary()}")
            remaining = deadline - loop.time()
            if remaining <= 0:
                extra = f"\nlast predicate error: {last_error!r}" if last_error is not None else ""
                raise TimeoutError(
                    f"timed out after {timeout_s}s waiting for {what}\n{self.state.summary()}{extra}"
                )
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), remaining)


def _truthy(value: Any) -> bool:
    if isinstance(value, np.ndarray):
        return bool(value.size) and bool(value.all())
    return bool(value)


class SyncViserProbe:
    """A :class:`ViserProbe` driven from synchronous code: its event loop runs in a daemon thread.
    Reads (``nodes``, ``messages``, ``state``, ...) return snapshots taken on that loop, so they are
    consistent and never change under the caller; predicates of :meth:`wait_for` run on the loop."""

    def __init__(self, url: str, **connect_kwargs: Any) -> None:
        self.url = url
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="viser-probe", daemon=True)
        self._thread.start()
        self._cm = ViserProbe.connect(url, **connect_kwargs)
        try:
            self.probe: ViserProbe = self._run(self._cm.__aenter__(), timeout_s=30.0)
        except BaseException:
            self._stop_loop()
            raise
        self._closed = False

    def _run(self, coro: Any, timeout_s: float | None = None) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout_s)

    def _call(self, fn: Callable[[], Any]) -> Any:
        async def run() -> Any:
            return fn()

        return self._run(run(), timeout_s=30.0)

    def _stop_loop(self) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5.0)
        if not self._thread.is_alive():
            self._loop.close()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._run(self._cm.__aexit__(None, None, None), timeout_s=10.0)
        finally:
            self._stop_loop()

    def __enter__(self) -> SyncViserProbe:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- state --------------------------------------------------------------------------------------

    @property
    def state(self) -> ProbeState:
        return self._call(self.probe.state.snapshot)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name in ("probe", "url"):
            raise AttributeError(name)
        if callable(getattr(ProbeState, name, None)):
            # Methods (find_strings, find_points_near, of_type, summary, ...) run on the loop.
            return lambda *a, **kw: self._call(lambda: getattr(self.probe.state, name)(*a, **kw))
        return self._call(lambda: getattr(self.probe.state.snapshot(), name))

    # -- actions ------------------------------------------------------------------------------------

    def wait_for(
        self, predicate: Predicate, timeout_s: float = 5.0, *, description: str | None = None
    ) -> Any:
        return self._run(self.probe.wait_for(predicate, timeout_s, description=description), timeout_s + 10.0)

    def wait_closed(self, timeout_s: float = 5.0) -> ProbeState:
        self._run(self.probe.wait_closed(timeout_s), timeout_s + 10.0)
        return self.state

    def send(self, message: Mapping[str, Any]) -> None:
        self._run(self.probe.send(message), 10.0)

    def send_camera(self, *args: Any, **kwargs: Any) -> dict[str, Any]:
        return self._run(self.probe.send_camera(*args, **kwargs), 10.0)


def open_probe(url: str, **connect_kwargs: Any) -> SyncViserProbe:
    """``with open_probe(url) as probe: probe.wait_for(...)`` -- see :class:`SyncViserProbe`."""
    return SyncViserProbe(url, **connect_kwargs)


def _replay_done(state: ProbeState) -> bool:
    return state.replay_done


def probe_scene(
    url: str,
    *,
    until: Predicate | None = None,
    timeout_s: float = 5.0,
    description: str | None = None,
    **connect_kwargs: Any,
) -> ProbeState:
    """Connect, wait until ``until(state)`` (default: the end of the initial replay), disconnect and
    return the final :class:`ProbeState`. Usable from plain synchronous code, even inside a running
    event loop (the probe runs its own loop in a worker thread)."""
    predicate = until or _replay_done
    if until is None and description is None:
        description = "the end of the initial replay (ReplayDoneMessage)"

    async def run() -> ProbeState:
        async with ViserProbe.connect(url, **connect_kwargs) as probe:
            await probe.wait_for(predicate, timeout_s, description=description)
            return probe.state

    with concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="viser-probe") as pool:
        return pool.submit(asyncio.run, run()).result()
