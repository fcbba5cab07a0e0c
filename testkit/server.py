"""The app on a real loopback port, for tests that need real websockets (viser probe, browser)."""

from __future__ import annotations

import contextlib
import os
import socket
import threading
import time

import uvicorn

from app.web.factory import create_app
from app.web.settings import Settings

# The experimenter token of the benchmarks' servers (the tests' browser servers have their own).
BENCH_ADMIN_TOKEN = "bench-token-" + "x" * 20


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveServer:
    """The app on uvicorn in a thread, on a free loopback port (for websockets from real clients)."""

    def __init__(self, settings: Settings, *, forwarded_allow_ips: str | None = None) -> None:
        """`forwarded_allow_ips`: the peers whose X-Forwarded-* uvicorn believes (its default: 127.0.0.1)."""
        self.app = create_app(settings)
        self.port = free_port()
        config = uvicorn.Config(
            self.app,
            host="127.0.0.1",
            port=self.port,
            log_level="warning",
            ws_per_message_deflate=False,
            forwarded_allow_ips=forwarded_allow_ips,
        )
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def start(self) -> LiveServer:
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.02)
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(30)


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    fd_dir = f"/proc/{pid}/fd"
    for fd in os.listdir(fd_dir):
        try:
            target = os.readlink(f"{fd_dir}/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    return inodes


def child_pids(pid: int) -> list[int]:
    """The processes whose parent is `pid` (Linux /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            with contextlib.suppress(OSError, IndexError, ValueError), open(f"/proc/{entry}/stat") as f:
                if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(entry))
    return out


def listening_sockets(pid: int | None = None) -> dict[int, str]:
    """port -> local address of every listening TCP socket of this machine, or of process `pid` only
    (from /proc; other tests may be listening at the same time)."""
    owned = _socket_inodes(pid) if pid is not None else None
    out = {}
    for path, family in (("/proc/net/tcp", 4), ("/proc/net/tcp6", 6)):
        try:
            with open(path) as f:
                lines = f.read().splitlines()[1:]
        except FileNotFoundError:
            continue
        for line in lines:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state != "0A":  # LISTEN
                continue
            if owned is not None and inode not in owned:
                continue
            addr, port = local.split(":")
            out[int(port, 16)] = f"v{family}:{addr}"
    return out
