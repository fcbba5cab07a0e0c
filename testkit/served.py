"""`treasurehunt serve` in a child process, for tests that kill it (`kill -9`) and start it again."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx

from testkit.server import free_port


class Served:
    """One data directory and port; `start()` / `kill()` (SIGKILL: a crash) / `stop()` (SIGTERM). `env`:
    TREASUREHUNT_* settings of this instance (e.g. TREASUREHUNT_WORKER_ID, TREASUREHUNT_DATABASE_URL: without
    one it uses the SQLite file in `data_dir`, whatever the test process's environment says)."""

    def __init__(
        self, data_dir: Path, token: str, port: int | None = None, env: dict[str, str] | None = None
    ) -> None:
        self.data_dir, self.token = data_dir, token
        self.env = dict(env or {})
        self.port = port or free_port()
        self.proc: subprocess.Popen | None = None
        self.log = data_dir.parent / f"serve-{self.port}.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 60) -> Served:
        env = {**os.environ, "TREASUREHUNT_ADMIN_TOKEN": self.token}
        env.pop("TREASUREHUNT_DATABASE_URL", None)
        env.update(self.env)
        cmd = [
            sys.executable,
            "-m",
            "app.cli",
            "serve",
            "--port",
            str(self.port),
            "--data-dir",
            str(self.data_dir),
        ]
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(
                    f"serve exited with {self.proc.returncode}: {self.log.read_text()[-2000:]}"
                )
            try:
                if httpx.get(self.url + "/api/catalog", timeout=2).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise RuntimeError(f"serve did not answer within {timeout_s} s: {self.log.read_text()[-2000:]}")

    def kill(self) -> None:
        assert self.proc is not None
        os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(30)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(30)
