"""The nginx configuration of tools/nginx.py, run by Debian's nginx in front of tiny HTTP
servers that answer with their name: a request without the th_instance cookie goes to any instance, a pinned
one to its instance, to another when that one is down; a watch run's path goes by its run id, before the
cookie; a request to an instance that dies mid-request is sent again only when it is a GET (a POST gets
502: nginx never re-sends one an instance may have acted on). Skipped without nginx, unless
TREASUREHUNT_REQUIRE_POSTGRES=1 (CI installs it)."""

from __future__ import annotations

import contextlib
import os
import subprocess
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import httpx
import pytest

from testkit.nginx import NGINX, nginx_available, nginx_config, nginx_http_config, running_nginx


@pytest.fixture
def nginx():
    if not nginx_available():
        if os.environ.get("TREASUREHUNT_REQUIRE_POSTGRES") == "1":
            pytest.fail(f"TREASUREHUNT_REQUIRE_POSTGRES=1 but {NGINX} is missing (apt-get install nginx)")
        pytest.skip(f"Debian's nginx ({NGINX}) is missing")


class Named(ThreadingHTTPServer):
    """Answers every request with its name; `dies_mid_request`: reads the request, then drops it."""

    daemon_threads = True

    def __init__(self, name: str) -> None:
        self.name = name
        self.dies_mid_request = False
        super().__init__(("127.0.0.1", 0), _Handler)
        threading.Thread(target=self.serve_forever, daemon=True).start()

    @property
    def port(self) -> int:
        return self.server_address[1]

    def down(self) -> None:
        self.shutdown()
        self.server_close()


class _Handler(BaseHTTPRequestHandler):
    def _answer(self) -> None:
        length = int(self.headers.get("content-length") or 0)
        self.rfile.read(length)
        if self.server.dies_mid_request:
            self.close_connection = True
            self.connection.shutdown(2)  # as a killed process's socket: no response at all
            return
        body = f"{self.server.name} {self.headers.get('host')}".encode()
        self.send_response(200)
        self.send_header("content-length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    do_GET = do_POST = _answer

    def log_message(self, *args) -> None:
        pass


@pytest.fixture
def servers(nginx):
    made = {name: Named(name) for name in ("a", "b")}
    yield made
    for server in made.values():
        with contextlib.suppress(Exception):
            server.down()


def _who(client: httpx.Client, path: str, cookie: str | None = None, method: str = "GET") -> str:
    headers = {"cookie": f"th_instance={cookie}"} if cookie else {}
    r = client.request(method, path, headers=headers, content=b"x" if method == "POST" else None)
    return r.text.split()[0] if r.status_code == 200 else str(r.status_code)


def test_sticky_by_cookie_with_failover_and_run_ids(servers, tmp_path):
    ports = {name: s.port for name, s in servers.items()}
    with running_nginx(ports, run_dir=tmp_path) as url, httpx.Client(base_url=url, timeout=30) as c:
        assert {_who(c, "/api/catalog") for _ in range(4)} == {"a", "b"}  # no cookie: both
        assert [_who(c, "/api/catalog", "a") for _ in range(4)] == ["a"] * 4
        assert [_who(c, "/api/catalog", "b") for _ in range(4)] == ["b"] * 4
        assert _who(c, "/api/catalog", "zz") in {"a", "b"}  # a stale name: any
        # a watch run's requests and sockets go by its id, whatever the cookie says
        assert _who(c, "/api/runs/b-3f2a", "a") == "b"
        assert _who(c, "/ws/viser/a-3f2a", "b") == "a"
        assert _who(c, "/api/runs/ab-3f2a", "b") == "b"  # not a's run: `a-` is the whole prefix
        # nginx forwards the Host with its port: the app's Origin check compares against it
        r = c.get("/api/catalog")
        assert r.text.split()[1] == url.removeprefix("http://")
        servers["a"].down()
        # pinned to a dead instance: the other answers, GET and POST (a refused connection sent nothing)
        assert _who(c, "/api/catalog", "a") == "b"
        assert _who(c, "/api/study/s/resume", "a", method="POST") == "b"
        assert {_who(c, "/api/catalog") for _ in range(4)} == {"b"}


def test_an_instance_dying_mid_request_re_sends_gets_only(servers, tmp_path):
    ports = {name: s.port for name, s in servers.items()}
    with running_nginx(ports, run_dir=tmp_path) as url, httpx.Client(base_url=url, timeout=30) as c:
        servers["a"].dies_mid_request = True
        # a POST that reached a may have been acted on: not sent again; the page's reload (/resume) follows
        assert _who(c, "/api/study/s/passive/answer", "a", method="POST") == "502"
    with running_nginx(ports, run_dir=tmp_path / "again") as url, httpx.Client(base_url=url, timeout=30) as c:
        assert _who(c, "/api/study/s/view", "a") == "b"  # idempotent: the backup answers it
        # a failed a is left alone for fail_timeout (10 s): the next POST goes to b at once
        assert _who(c, "/api/study/s/passive/answer", "a", method="POST") == "b"
    for run in (tmp_path, tmp_path / "again"):
        assert "upstream prematurely closed" in (run / "error.log").read_text()


def test_the_config_for_three_machines_passes_nginx_t(nginx, tmp_path):
    instances = {"a": "10.0.0.5:8000", "b": "10.0.0.6:8000", "c": 8003}
    text = nginx_config(instances, 8080, tmp_path)
    for name in instances:
        assert f"upstream th_{name} {{" in text
    assert text.count(" backup;") == 3 * 2  # each upstream: the two others
    conf = tmp_path / "nginx.conf"
    conf.write_text(text)
    checked = subprocess.run(
        [NGINX, "-t", "-p", str(tmp_path), "-e", str(tmp_path / "error.log"), "-c", str(conf)],
        capture_output=True,
        text=True,
    )
    assert checked.returncode == 0, checked.stderr


@pytest.mark.parametrize(
    ("instances", "message"),
    [
        ({}, "at least one instance"),
        ({"A": 8001}, "TREASUREHUNT_WORKER_ID"),
        ({"a;": 8001}, "TREASUREHUNT_WORKER_ID"),
        ({"a": 0}, "1..65535"),
        ({"a": "10.0.0.5"}, "host:port"),
        ({"a": "x:1; }"}, "host:port"),
    ],
)
def test_bad_instances_are_refused_by_name(instances, message):
    with pytest.raises(ValueError, match=message):
        nginx_http_config(instances, 80)


def test_the_docs_show_what_the_generator_writes():
    docs = (Path(__file__).resolve().parents[3] / "docs" / "app.md").read_text()
    shown = docs.split("## Several app instances", 1)[1].split("```nginx\n", 1)[1].split("```", 1)[0]
    assert shown == nginx_http_config({"a": "10.0.0.5:8000", "b": "10.0.0.6:8000"}, 80)
