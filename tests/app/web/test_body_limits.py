"""Every request body is bounded before it is parsed, and no error echoes the input back. What found it: an
8 MB JSON array to `POST /api/runs` was parsed on the event loop for 3.6 s (every participant's frames
stopped), and a 100 MB `pid` to `POST /api/study/demo/enter` came back whole in a 100,000,146-byte 422."""

from __future__ import annotations

import json
import socket
import time

import httpx
import pytest

from app.web.bodies import JSON_BODY_BYTES, MULTIPART_OVERHEAD_BYTES, largest_body_bytes
from app.web.settings import Settings
from testkit.nginx import nginx_http_config
from testkit.server import LiveServer

ENTER = "/api/study/demo/enter"
HUNDRED_MB = 100_000_000


def _json_of_size(n_bytes: int) -> bytes:
    """An enter request padded (in `pid`) to exactly `n_bytes`."""
    bare = json.dumps({"pid": "", "consent": True}).encode()
    body = json.dumps({"pid": "x" * (n_bytes - len(bare)), "consent": True}).encode()
    assert len(body) == n_bytes
    return body


def _chunks(total_bytes: int, chunk_bytes: int = 1 << 20):
    sent = 0
    while sent < total_bytes:
        n = min(chunk_bytes, total_bytes - sent)
        yield b"x" * n
        sent += n


def test_a_json_body_one_byte_over_its_limit_is_refused_naming_the_limit_and_the_route(client):
    at_limit = client.post(
        ENTER, content=_json_of_size(JSON_BODY_BYTES), headers={"content-type": "application/json"}
    )
    assert at_limit.status_code == 422  # read and judged: the pid is too long
    r = client.post(
        ENTER, content=_json_of_size(JSON_BODY_BYTES + 1), headers={"content-type": "application/json"}
    )
    assert r.status_code == 413, r.text
    detail = r.json()["detail"]
    assert f"at most {JSON_BODY_BYTES} bytes" in detail and "POST /api/study/{study_id}/enter" in detail
    assert f"{JSON_BODY_BYTES + 1} bytes" in detail and "xxxx" not in detail
    assert r.headers["connection"] == "close"
    # the same for a body sent in chunks, without a Content-Length: counted as it comes
    r = client.post(ENTER, content=_chunks(JSON_BODY_BYTES + 1, 4096))
    assert r.status_code == 413 and "streamed body of more than" in r.json()["detail"]
    # every JSON route, whatever it takes: POST /api/runs (an 8 MB array was 3.6 s on the event loop)
    r = client.post("/api/runs", content=b"[" + b"0," * JSON_BODY_BYTES + b"0]")
    assert r.status_code == 413 and "POST /api/runs takes" in r.json()["detail"]
    assert client.app.state.store.list_participants("demo") == []  # nothing was entered


def test_an_upload_route_takes_its_file_limit_and_no_more(client, admin_headers, settings):
    limit = settings.max_upload_bytes + MULTIPART_OVERHEAD_BYTES
    files = {"file": ("p.json", b"x" * (limit + 1))}
    r = client.post("/api/uploads/params", files=files, headers=admin_headers)
    assert r.status_code == 413 and f"POST /api/uploads/params takes at most {limit} bytes" in r.text
    big = b"{}" + b" " * (settings.max_upload_bytes - 2)  # the largest file the route takes
    r = client.post("/api/uploads/params", files={"file": ("p.json", big)}, headers=admin_headers)
    assert r.status_code != 413, r.text  # judged by the route (a params file that is not one: 422)


def test_a_422_never_echoes_the_input(client):
    pid = "secret-" * 8000  # 56 kB: within the limit, far over pid's 200 characters
    r = client.post(ENTER, json={"pid": pid, "consent": "perhaps", "x" * 5000: 1})
    assert r.status_code == 422
    assert "secret-secret-" not in r.text and "perhaps" not in r.text and "x" * 200 not in r.text
    assert len(r.content) < 2000
    problems = r.json()["detail"]
    assert {p["loc"][-1][:10] for p in problems} == {"pid", "consent", "x" * 10}
    assert all(set(p) == {"loc", "msg", "type"} for p in problems)
    assert any("at most 200 characters" in p["msg"] for p in problems)


def test_nginx_takes_the_apps_largest_body(monkeypatch):
    text = nginx_http_config({"a": 8001}, 80)
    assert f"client_max_body_size {largest_body_bytes(Settings())};" in text
    monkeypatch.setenv("TREASUREHUNT_MAX_UPLOAD_BYTES", "1000000")  # the app's settings move nginx's too
    assert f"client_max_body_size {50_000_000 + MULTIPART_OVERHEAD_BYTES};" in nginx_http_config(
        {"a": 8001}, 80
    )


def _raw_post(
    server: LiveServer, path: str, head: dict[str, str], body, timeout_s: float = 30
) -> tuple[int, bytes]:
    """POST over a plain socket, sending `body` (an iterable of chunks) until the server answers or closes;
    the status and the response's body."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=timeout_s) as s:
        lines = [
            f"POST {path} HTTP/1.1",
            f"Host: 127.0.0.1:{server.port}",
            *(f"{k}: {v}" for k, v in head.items()),
        ]
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        s.setblocking(False)
        response = b""
        for chunk in body:
            try:
                s.sendall(chunk)
            except BlockingIOError:
                time.sleep(0.01)
            except OSError:
                break  # the server answered and closed: read what it said
            try:
                response += s.recv(1 << 16)
                if response:
                    break
            except BlockingIOError:
                pass
        s.setblocking(True)
        try:
            while b"\r\n\r\n" not in response or len(response.split(b"\r\n\r\n", 1)[1]) < _length(response):
                part = s.recv(1 << 16)
                if not part:
                    break
                response += part
        except OSError:
            pass
    head_bytes, _, payload = response.partition(b"\r\n\r\n")
    return int(head_bytes.split(b" ", 2)[1]), payload


def _length(response: bytes) -> int:
    for line in response.split(b"\r\n\r\n", 1)[0].split(b"\r\n")[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"content-length":
            return int(value)
    return 0


def _chunked(total_bytes: int, chunk_bytes: int = 1 << 16):
    for chunk in _chunks(total_bytes, chunk_bytes):
        yield f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n"
    yield b"0\r\n\r\n"


@pytest.fixture
def one_process_server(settings: Settings):
    server = LiveServer(settings.model_copy(update={"hunt_workers": 0})).start()
    yield server
    server.stop()


def test_a_100_mb_field_to_enter_is_refused_before_it_is_read(one_process_server):
    server = one_process_server
    prefix = b'{"consent": true, "pid": "'
    declared = {"Content-Type": "application/json", "Content-Length": str(HUNDRED_MB)}
    t0 = time.monotonic()
    status, payload = _raw_post(
        server, ENTER, declared, [prefix, *_chunks(HUNDRED_MB - len(prefix), 1 << 16)]
    )
    assert status == 413 and b"at most 65536 bytes" in payload and len(payload) < 500
    # streamed, no Content-Length: refused once 64 KiB have come, not after 100 MB
    streamed = {"Content-Type": "application/json", "Transfer-Encoding": "chunked"}
    status, payload = _raw_post(server, ENTER, streamed, _chunked(HUNDRED_MB))
    assert status == 413 and b"streamed body of more than 65536 bytes" in payload
    assert time.monotonic() - t0 < 10  # 100 MB read and parsed took seconds (and 400 MB of memory)
    assert httpx.get(server.url + "/api/catalog", timeout=10).status_code == 200  # and the app goes on
