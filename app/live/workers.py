"""The participants' hunts in worker processes: `worker_main` is a worker (its own store connection, a
`LocalHunts`, and a pipe to the app); `WorkerProcess` is the app's end of one (starts it, calls it, reads
what it tells, sees it die). `app.live.hunts.Hunts` decides which worker holds whose hunt.

The pipe carries pickled tuples: `("call", id, method, args)` → `("ret", id, ok, value)`;
`("keys", participant, forward, turn)` one way (no reply: a key must not wait); from the worker
`("ready", port)`, `("hud", participant, hud)` and `("done", participant, episode_index)`, in the order
the worker's hub made them (so the runner has moved on before the page reads `ended`); what piled up
travels as one `("batch", [...])`.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import itertools
import logging
import multiprocessing
import queue
import signal
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from app.live.local_hunts import LocalHunts
from app.store import Store

log = logging.getLogger("treasurehunt.hunts")

READY_TIMEOUT_S = 120.0  # a worker imports numpy, viser, the simulator: ~2 s alone, far more on a busy box
CALL_TIMEOUT_S = 30.0


class HuntsUnavailable(RuntimeError):
    """No worker can take a hunt now (all of them are restarting)."""


def worker_main(conn: Connection, database_url: str, name: str) -> None:
    """A worker process's entry point: serve `conn` until the app closes it or goes away."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the app stops us
    logging.basicConfig(level=logging.WARNING, format=f"%(levelname)s [{name}] %(name)s: %(message)s")
    send_lock = threading.Lock()

    def send(message: tuple) -> None:
        with send_lock, contextlib.suppress(OSError, EOFError, BrokenPipeError):
            conn.send(message)

    # What the hunts tell (HUDs, ends) leaves through a queue and a sender thread: a pipe write from the
    # frame loop is a system call, and each one let viser's event loop take the GIL for up to a switch
    # interval (the profile in docs/app.md, "Capacity"); the sender writes what piled up as one message.
    outbox: queue.SimpleQueue = queue.SimpleQueue()

    def sender() -> None:
        while (first := outbox.get()) is not None:
            batch = [first]
            with contextlib.suppress(queue.Empty):
                while len(batch) < 256:
                    batch.append(outbox.get_nowait())
            if None in batch:
                batch = batch[: batch.index(None)]
                send(("batch", batch))
                return
            send(("batch", batch))

    threading.Thread(target=sender, name="worker-sender", daemon=True).start()
    store = Store(database_url)
    local = LocalHunts(
        store,
        on_done=lambda p, i: outbox.put(("done", p, i)),
        on_hud=lambda p, hud: outbox.put(("hud", p, hud)),
    )
    calls = concurrent.futures.ThreadPoolExecutor(4, thread_name_prefix="worker-call")

    def answer(call_id: int, method: str, args: tuple) -> None:
        try:
            send(("ret", call_id, True, getattr(local, method)(*args)))
        except Exception as exc:  # the app re-raises it; ValueError keeps its type (a 4xx)
            kind = "ValueError" if isinstance(exc, ValueError) else type(exc).__name__
            send(("ret", call_id, False, (kind, str(exc))))

    send(("ready", local.port))
    reason = "stopped"
    try:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                reason = "crashed"  # the app died without closing us (kill -9): as its own recovery says
                break
            kind = message[0]
            if kind == "keys":
                with contextlib.suppress(Exception):
                    local.keys(*message[1:])
            elif kind == "call":
                calls.submit(answer, *message[1:])
            elif kind == "close":
                break
    finally:
        calls.shutdown(wait=True)
        local.close(reason)  # running hunts end, their rows committed
        outbox.put(None)  # the sender sends what is left, then stops
        store.close()
        with contextlib.suppress(OSError):
            conn.close()


class WorkerProcess:
    """The app's end of one worker process."""

    def __init__(
        self,
        slot: int,
        database_url: str,
        name: str,
        on_hud: Callable[[str, dict[str, Any]], None],
        on_done: Callable[[str, int], None],
        on_death: Callable[[WorkerProcess], None],
    ) -> None:
        self.slot = slot
        self.name = name
        self._on_hud, self._on_done, self._on_death = on_hud, on_done, on_death
        ctx = multiprocessing.get_context("spawn")  # never fork a process with threads
        self._conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(
            target=worker_main, args=(child, database_url, name), name=name, daemon=True
        )
        self._send_lock = threading.Lock()
        self._pending: dict[int, concurrent.futures.Future] = {}
        self._ids = itertools.count()
        self._ready = threading.Event()
        self.port: int | None = None
        self.alive = True
        self.closing = False
        self.process.start()
        child.close()
        self._reader = threading.Thread(target=self._read, name=f"{name}-reader", daemon=True)
        self._reader.start()

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> bool:
        return self._ready.wait(timeout_s) and self.alive

    def _send(self, message: tuple) -> None:
        with self._send_lock:
            self._conn.send(message)

    def call(self, method: str, *args: Any, timeout_s: float = CALL_TIMEOUT_S) -> Any:
        if not self.wait_ready():
            raise HuntsUnavailable(f"hunt worker {self.name} is not running")
        future: concurrent.futures.Future = concurrent.futures.Future()
        call_id = next(self._ids)
        self._pending[call_id] = future
        try:
            self._send(("call", call_id, method, args))
        except (OSError, EOFError):
            self._pending.pop(call_id, None)
            raise HuntsUnavailable(f"hunt worker {self.name} is gone") from None
        return future.result(timeout=timeout_s)

    def keys(self, participant_id: str, forward: int, turn: int) -> None:
        if self.alive and self._ready.is_set():
            with contextlib.suppress(OSError, EOFError):
                self._send(("keys", participant_id, forward, turn))

    def _read(self) -> None:
        while True:
            try:
                message = self._conn.recv()
            except (EOFError, OSError):
                break
            except Exception:
                log.exception("hunt worker %s: a message could not be read", self.name)
                continue
            for item in message[1] if message[0] == "batch" else (message,):
                self._handle(item)
        self._gone()

    def _handle(self, message: tuple) -> None:
        kind = message[0]
        try:
            if kind == "hud":
                self._on_hud(message[1], message[2])
            elif kind == "done":
                self._on_done(message[1], message[2])
            elif kind == "ret":
                future = self._pending.pop(message[1], None)
                if future is not None:
                    if message[2]:
                        future.set_result(message[3])
                    else:
                        kind_name, text = message[3]
                        error = (
                            ValueError(text)
                            if kind_name == "ValueError"
                            else RuntimeError(f"hunt worker {self.name}: {kind_name}: {text}")
                        )
                        future.set_exception(error)
            elif kind == "ready":
                self.port = message[1]
                self._ready.set()
        except Exception:
            log.exception("hunt worker %s: handling %r failed", self.name, kind)

    def _gone(self) -> None:
        self.alive = False
        self._ready.set()  # wake anyone waiting: they see alive = False
        for future in list(self._pending.values()):
            future.set_exception(HuntsUnavailable(f"hunt worker {self.name} stopped"))
        self._pending.clear()
        with contextlib.suppress(Exception):
            self.process.join(timeout=5)
        if not self.closing:
            self._on_death(self)

    def close(self, timeout_s: float = 15.0) -> None:
        """Stop the worker: its running hunts end `stopped` with their rows committed."""
        self.closing = True
        with contextlib.suppress(OSError, EOFError):
            self._send(("close",))
        self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(5)
        self._reader.join(timeout=5)
        with contextlib.suppress(OSError):
            self._conn.close()
