"""`treasurehunt serve` as a user starts it: prints the URL and token, serves, and shuts down cleanly."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import httpx
import pytest

from app.store import Store, database_url_for
from testkit.server import child_pids, free_port, listening_sockets


def start_serve(data_dir, port, *, lines_expected=2, env=None):
    env = {k: v for k, v in os.environ.items() if not k.startswith("TREASUREHUNT_")} | (env or {})
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--data-dir", str(data_dir)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    lines = [proc.stdout.readline() for _ in range(lines_expected)]
    deadline = time.monotonic() + 60
    while True:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/", timeout=2).status_code == 200:
                return proc, lines
        except httpx.TransportError:
            pass
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline, "serve did not answer"
        time.sleep(0.1)


def _hunt_workers(pid: int, n: int) -> list[int] | None:
    """The `n` child processes of `pid` that listen (the hunt workers' viser servers), once they all do."""
    listening = [c for c in child_pids(pid) if listening_sockets(c)]
    return listening if len(listening) == n else None


def _until(what, timeout_s: float = 120.0):
    deadline = time.monotonic() + timeout_s
    while not (value := what()):
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.2)
    return value


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_serve_prints_url_and_token_once_and_stops_cleanly(tmp_path, sig):
    port = free_port()
    proc, lines = start_serve(tmp_path / "data", port)
    try:
        assert lines[0].startswith(f"Treasure Hunt Lab on http://127.0.0.1:{port}/")
        assert lines[1].startswith("Experimenter token (shown once; keep it): ")
        token = lines[1].rsplit(" ", 1)[1].strip()
        before = set(listening_sockets(proc.pid))
        # the app process: its own port, nothing else yet
        assert before == {port}, before
        # the hunt workers it started (one per core), each with its viser server on loopback only
        workers = _until(lambda: _hunt_workers(proc.pid, os.cpu_count() or 1))
        hub_ports = {p for w in workers for p in listening_sockets(w)}
        assert len(hub_ports) == len(workers), hub_ports
        assert all(set(listening_sockets(w).values()) == {"v4:0100007F"} for w in workers)
        r = httpx.post(
            f"http://127.0.0.1:{port}/api/runs",
            json={"scenario": "lab-1", "condition": "fog", "strategies": [{"name": "wall-follow"}]},
            timeout=30,
        )
        assert r.status_code == 201, r.text
        run_id = r.json()["run_id"]
        deadline = time.monotonic() + 30
        while httpx.get(f"http://127.0.0.1:{port}/api/runs/{run_id}").json()["t_s"] < 1.0:
            assert time.monotonic() < deadline
            time.sleep(0.1)
        viser_ports = set(listening_sockets(proc.pid)) - before
        assert len(viser_ports) == 1, "the run's viser server is not listening"
        assert listening_sockets(proc.pid)[next(iter(viser_ports))] == "v4:0100007F"  # on loopback
        assert (
            httpx.get(
                f"http://127.0.0.1:{port}/api/sessions", headers={"Authorization": f"Bearer {token}"}
            ).status_code
            == 200
        )
    finally:
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    listening = listening_sockets()
    assert port not in listening and not ((viser_ports | hub_ports) & set(listening))
    assert not [w for w in workers if os.path.exists(f"/proc/{w}")], "a hunt worker outlived serve"
    # the interrupted episode was committed, with an end row saying it was stopped
    with Store(database_url_for(tmp_path / "data")) as store:
        (summary,) = store.list_sessions(kind="watch")
        (log,) = store.episode_logs(summary.id)
        assert log.end is not None and log.end["reason"] == "stopped" and len(log.steps) >= 10

    proc, lines = start_serve(tmp_path / "data", port, lines_expected=1)  # the second start: no token
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert lines[0].startswith("Treasure Hunt Lab on") and "token" not in out


def test_serve_refuses_a_bad_database_url_without_a_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--database-url", "nosuchdb://x", "--port", "8999"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "nosuchdb" in proc.stderr and "postgresql+psycopg://" in proc.stderr
