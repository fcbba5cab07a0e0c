"""nginx (open source, no nginx-plus `sticky`) in front of several `treasurehunt serve` instances: the
configuration that `python tools/nginx.py` prints for a deployment, and Debian's nginx running it for the
tests and benchmarks of several instances.

| function | what |
|---|---|
| `nginx_http_config(instances, listen_port)` | maps, upstreams and the server block (docs/app.md) |
| `nginx_config(instances, listen_port, run_dir)` | a whole nginx.conf whose pid, logs and temp paths are |
|                                                 | under `run_dir` (one worker process) |
| `running_nginx(instances, listen_port=None)` | a context manager: Debian's /usr/sbin/nginx on that |
|                                              | config as the current user, its URL while it runs |

Routing (docs/app.md, "Several app instances"): each instance pins its clients with the cookie
`th_instance=<worker id>` (app.web.routing); `map $cookie_th_instance` sends a pinned request to that
instance's upstream, where every other instance is a `backup` (so a request pinned to a dead instance goes
to a live one, which pins the client to itself), a request without the cookie to the upstream of all. A
watch run's requests and sockets go by their run id's prefix (`a-3f2a…`) to the instance that holds the run,
before the cookie. A request that could not be sent (connection refused, connect timeout) goes to the next
server; nginx never re-sends a POST that reached an instance (no `non_idempotent`): the client gets 502.

`instances` maps each worker id (`TREASUREHUNT_WORKER_ID`) to its port on 127.0.0.1 or to "host:port".
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

NGINX = "/usr/sbin/nginx"
WORKER_ID = re.compile(r"^[a-z0-9]{1,16}$")  # as app.web.settings.Settings.worker_id (non-empty)
RUN_PATHS = "api/runs|ws/runs|ws/viser"  # the paths that carry a watch run's id (app.web.runs, the relay)
# the access log names the instance that answered each request (the tests and benchmarks read it)
LOG_FORMAT = '$remote_addr [$time_iso8601] "$request" $status upstream=$upstream_addr pin=$cookie_th_instance'


def _address(where: int | str) -> str:
    if isinstance(where, int):
        if not 0 < where < 65536:
            raise ValueError(f"an instance's port must be 1..65535, got {where}")
        return f"127.0.0.1:{where}"
    if not re.fullmatch(r"[A-Za-z0-9.\-\[\]:]+:\d{1,5}", where):
        raise ValueError(f"an instance's address must be host:port, got {where!r}")
    return where


def _check(instances: dict[str, int | str]) -> dict[str, str]:
    if not instances:
        raise ValueError("nginx needs at least one instance")
    for name in instances:
        if not WORKER_ID.fullmatch(name):
            raise ValueError(
                f"an instance's name is its TREASUREHUNT_WORKER_ID (a-z, 0-9, ≤ 16), got {name!r}"
            )
    return {name: _address(where) for name, where in instances.items()}


def nginx_http_config(
    instances: dict[str, int | str],
    listen_port: int,
    *,
    listen_host: str = "",
    connect_timeout_s: int = 2,
    http_timeout_s: int = 300,
    socket_timeout_s: int = 3600,
    max_body_bytes: int | None = None,
) -> str:
    """The http-level configuration: maps, one upstream per instance (the others its backups), one of all
    of them, and the server. `connect_timeout_s`: how long a dead machine (no refusal) holds a request
    before the next server; `http_timeout_s`, `socket_timeout_s`: reads of a request and of a websocket;
    `max_body_bytes`: nginx's body limit, by default the app's largest (app.web.bodies.largest_body_bytes,
    of the app's settings in this environment: TREASUREHUNT_MAX_UPLOAD_BYTES), so the two agree: nginx
    passes every body the app takes, and the app bounds each route's."""
    if max_body_bytes is None:
        from app.web.bodies import largest_body_bytes
        from app.web.settings import Settings

        max_body_bytes = largest_body_bytes(Settings())
    addresses = _check(instances)
    listen = f"{listen_host}:{listen_port}" if listen_host else str(listen_port)
    lines = [
        "# Treasure Hunt Lab: sticky by the th_instance cookie (tools/nginx.py, docs/app.md)",
        "map $cookie_th_instance $th_sticky {",
        "    default th_all;",
        *(f"    {name} th_{name};" for name in addresses),
        "}",
        "# a watch run's id starts with its instance's name: its requests and sockets go there",
        "map $request_uri $th_upstream {",
        "    default $th_sticky;",
        *(f"    ~^/({RUN_PATHS})/{name}- th_{name};" for name in addresses),
        "}",
        "map $http_upgrade $th_connection {",
        "    default upgrade;",
        '    ""      close;',
        "}",
    ]
    for name, address in addresses.items():
        lines.append(f"upstream th_{name} {{")
        lines.append(f"    server {address} max_fails=1 fail_timeout=10s;")
        lines += [f"    server {other} backup;" for n, other in addresses.items() if n != name]
        lines.append("}")
    lines.append("upstream th_all {")
    lines += [f"    server {address} max_fails=1 fail_timeout=10s;" for address in addresses.values()]
    lines.append("}")
    lines += [
        "server {",
        f"    listen {listen};",
        f"    client_max_body_size {max_body_bytes};  # the app's largest route limit (app.web.bodies)",
        "    proxy_http_version 1.1;",
        "    proxy_set_header Upgrade $http_upgrade;",
        "    proxy_set_header Connection $th_connection;",
        "    proxy_set_header Host $http_host;  # with its port: the app's Origin checks compare against it",
        "    proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;",
        "    proxy_set_header X-Forwarded-Proto $scheme;  # behind https: Secure cookies",
        f"    proxy_connect_timeout {connect_timeout_s}s;",
        "    # not sent (refused, connect timeout): the next server; a POST once sent is never sent again",
        "    proxy_next_upstream error timeout;",
        "    location / {",
        "        proxy_pass http://$th_upstream;",
        f"        proxy_read_timeout {http_timeout_s}s;",
        "    }",
        "    location /ws/ {  # the hunt's, the watch run's and the viser sockets",
        "        proxy_pass http://$th_upstream;",
        f"        proxy_read_timeout {socket_timeout_s}s;",
        f"        proxy_send_timeout {socket_timeout_s}s;",
        "    }",
        "}",
    ]
    return "\n".join(lines) + "\n"


def nginx_config(
    instances: dict[str, int | str], listen_port: int, run_dir: str | Path | None = None, **http: int | str
) -> str:
    """A whole nginx.conf: one worker process, and with `run_dir` its pid, error and access logs and
    temp paths there (so it runs as any user, beside a system nginx); `http` as `nginx_http_config`."""
    run = Path(run_dir).resolve() if run_dir is not None else None
    main = ["worker_processes 1;"]
    if run is not None and os.geteuid() == 0:
        main.append("user root root;  # its workers write the temp paths of run_dir, as the master does")
    if run is not None:
        main += [f"pid {run / 'nginx.pid'};", f"error_log {run / 'error.log'} info;"]
    http_lines = [f"log_format th '{LOG_FORMAT}';"]
    if run is not None:
        http_lines.append(f"access_log {run / 'access.log'} th;")
        for kind in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi"):
            http_lines.append(f"{kind}_temp_path {run / ('tmp-' + kind)};")
    body = nginx_http_config(instances, listen_port, **http)
    http_block = "".join(f"    {line}\n" if line else "\n" for line in [*http_lines, *body.splitlines()])
    return "\n".join(main) + "\nevents {\n    worker_connections 1024;\n}\nhttp {\n" + http_block + "}\n"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def nginx_available() -> bool:
    return os.access(NGINX, os.X_OK)


@contextlib.contextmanager
def running_nginx(
    instances: dict[str, int | str],
    listen_port: int | None = None,
    *,
    run_dir: str | Path | None = None,
    timeout_s: float = 30.0,
    **http: int | str,
) -> Iterator[str]:
    """Debian's nginx in front of `instances` (worker id → port) on 127.0.0.1:`listen_port` (a free one by
    default), as the current user, from a config in `run_dir` (a temp dir by default; its access.log names
    the instance that answered each request); yields its URL and stops it on exit."""
    if not nginx_available():
        raise FileNotFoundError(f"{NGINX} is missing: apt-get install nginx (Debian)")
    port = listen_port or _free_port()
    with contextlib.ExitStack() as stack:
        if run_dir is None:
            run_dir = stack.enter_context(tempfile.TemporaryDirectory(prefix="th-nginx-"))
        run = Path(run_dir).resolve()
        run.mkdir(parents=True, exist_ok=True)
        conf = run / "nginx.conf"
        conf.write_text(nginx_config(instances, port, run, listen_host="127.0.0.1", **http))
        cmd = [NGINX, "-p", str(run), "-e", str(run / "error.log"), "-c", str(conf), "-g", "daemon off;"]
        checked = subprocess.run([*cmd, "-t"], capture_output=True, text=True)
        if checked.returncode != 0:
            raise RuntimeError(f"nginx refused its config {conf}: {checked.stderr.strip()}")
        with open(run / "stdout.log", "ab") as out:
            proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT)
        stack.callback(_stop, proc)
        _wait_listening(proc, port, run, timeout_s)
        yield f"http://127.0.0.1:{port}"


def _wait_listening(proc: subprocess.Popen, port: int, run: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            log = (run / "error.log").read_text() if (run / "error.log").exists() else ""
            raise RuntimeError(f"nginx exited with {proc.returncode}: {log[-2000:]}")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=1):
            return
        time.sleep(0.05)
    raise RuntimeError(f"nginx did not listen on {port} within {timeout_s} s")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()  # SIGTERM: nginx's fast shutdown (its workers too)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(15)
