"""A strategy in a process of its own, fed only pickled TaskInfo and Observations (for the conformance test).

The child is started with the "spawn" method, so it shares no memory with the process that holds the
world; once its strategy is built it installs an audit hook that refuses opening any file but code (lazy
imports), and every socket, process and exec, so it cannot read a scenario file either. What it can know
is what it is sent.
"""

from __future__ import annotations

import copyreg
import io
import pickle
import sys
import traceback
from types import MappingProxyType

FORBIDDEN = (
    "socket.",
    "subprocess.",
    "os.system",
    "os.exec",
    "os.posix_spawn",
    "os.fork",
    "os.spawn",
    "shutil.",
)
CODE = (".py", ".pyc", ".so")  # lazy imports still read code; no data file (a scenario, a log) may be opened
CACHE = "/__pycache__/"  # compiled code: .pyc, and numba's kernel caches (.nbi, .nbc), read or written


def read_only(d: dict) -> MappingProxyType:
    return MappingProxyType(d)


def dumps(obj: object) -> bytes:
    """Pickle with support for the read-only mappings in Observation, without touching copyreg globally."""
    buffer = io.BytesIO()
    pickler = pickle.Pickler(buffer, protocol=pickle.HIGHEST_PROTOCOL)
    pickler.dispatch_table = copyreg.dispatch_table.copy()
    pickler.dispatch_table[MappingProxyType] = lambda m: (read_only, (dict(m),))
    pickler.dump(obj)
    return buffer.getvalue()


def _seal() -> None:
    def hook(event: str, args: tuple) -> None:
        if event == "open":
            path = args[0]
            if isinstance(path, str | bytes) and str(path).endswith(CODE) and args[1] in (None, "r", "rb"):
                return
            if isinstance(path, str) and (CACHE in path or path.endswith(CACHE[:-1])):
                return  # (numba first opens the cache directory itself, to see that it may write there)
            raise PermissionError(f"the strategy process may not open {path!r}")
        if event.startswith(FORBIDDEN):
            raise PermissionError(f"the strategy process may not {event} {args[:1]!r}")

    sys.addaudithook(hook)


def serve(conn, name: str) -> None:  # runs in the child
    """Answer batches: ("reset", [(key, task, seed)]) makes one strategy per key; ("act", [(key, obs)])
    returns [(key, action)]. Batching many episodes per message keeps the process round trips few."""
    from strategies.registry import make_strategy

    strategies = {}
    make_strategy(name)  # import everything the strategy needs before the seal
    _seal()
    while True:
        kind, payload = pickle.loads(conn.recv_bytes())
        try:
            if kind == "reset":
                strategies = {}
                for key, task, seed in payload:
                    strategies[key] = make_strategy(name)
                    strategies[key].reset(task=task, seed=seed)
                reply = ("ok", None)
            elif kind == "act":
                reply = ("actions", [(key, strategies[key].act(obs)) for key, obs in payload])
            elif kind == "probe":  # the test checks that the seal holds
                try:
                    open(payload).close()
                    reply = ("opened", payload)
                except PermissionError as exc:
                    reply = ("refused", str(exc))
            else:
                break
        except Exception:
            reply = ("error", traceback.format_exc())
        conn.send_bytes(pickle.dumps(reply))
