"""Retries of the API's two HTTP clients (`contract.http_retry`, shared by `worker.api_client.WorkerApi`
and `nacrelab.client.Client`) against a real HTTP server on a loopback port (the standard library's,
not NacreLab: it fails on purpose). Transient failures (503, 502, a refused connection, bytes that do
not hash as claimed) are retried and the file arrives whole; a 4xx is answered at once, a 429 with
Retry-After included (the Python client's error carries the Retry-After); a POST is not repeated once
it reached the server.
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from email.utils import format_datetime
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import httpx
import pytest
from harness import free_port

from contract import http_retry
from contract.worker_api import SHA256_HEADER, job_path
from nacrelab.client import APIError, Client
from worker.api_client import ApiError, WorkerApi

FAST = http_retry.Backoff(retries=4, backoff_s=0.01, backoff_max_s=0.05)
JOB = "0123456789abcdef0123456789abcdef"


class Flaky(BaseHTTPRequestHandler):
    """Answers the first `fail` requests (the server's `state`) with `code` and `headers`, then does
    the real thing: a PUT stores its body and answers its SHA-256 (400 with `refuse`), a POST answers
    a count, a GET sends `served` with its SHA-256 header (a wrong one the first `wrong_hash` times)."""

    protocol_version = "HTTP/1.1"

    def setup(self) -> None:
        super().setup()
        self.state = self.server.state  # type: ignore[attr-defined]

    def _answer(self, code: int, body: bytes, headers: dict[str, str] | None = None) -> None:
        self.send_response(code)
        for k, v in {"Content-Type": "application/json", **(headers or {})}.items():
            self.send_header(k, v)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def _failing(self) -> bool:
        st = self.state
        st["requests"].append((self.command, self.path))
        if len(st["requests"]) <= st["fail"]:
            self._answer(st["code"], json.dumps({"detail": f"try later ({st['code']})"}).encode(), st["headers"])
            return True
        return False

    def do_PUT(self) -> None:  # noqa: N802
        body = self.rfile.read(int(self.headers["Content-Length"]))
        self.state["bodies"].append(body)
        if self._failing():
            return
        if self.state["refuse"]:
            self._answer(400, json.dumps({"detail": "X-Content-SHA256: not a hex SHA-256"}).encode())
            return
        sha = hashlib.sha256(body).hexdigest()
        self.state["stored"] = body
        self._answer(200, json.dumps({"stored": self.path.rsplit("/", 1)[1], "sha256": sha}).encode())

    def do_POST(self) -> None:  # noqa: N802
        self.rfile.read(int(self.headers.get("Content-Length") or 0))
        if not self._failing():
            self._answer(200, json.dumps({"deliveries": len(self.state["requests"])}).encode())

    def do_GET(self) -> None:  # noqa: N802
        if self._failing():
            return
        data = self.state["served"]
        sha = hashlib.sha256(data).hexdigest()
        if self.state["wrong_hash"]:
            self.state["wrong_hash"] -= 1
            sha = "0" * 64
        self._answer(200, data, {"Content-Type": "application/x-hdf5", SHA256_HEADER: sha})

    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture
def server() -> Iterator[dict]:
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Flaky)
    httpd.state = {"fail": 0, "code": 503, "headers": {}, "requests": [], "bodies": [], "stored": None,  # type: ignore[attr-defined]
                   "refuse": False, "served": b"", "wrong_hash": 0}
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield {"url": f"http://127.0.0.1:{httpd.server_port}", "state": httpd.state}  # type: ignore[attr-defined]
    finally:
        httpd.shutdown()
        httpd.server_close()


@pytest.fixture
def a_file(tmp_path: Path) -> Path:
    path = tmp_path / "checkpoint.h5"
    path.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 4000)  # ~1 MB, several blocks
    return path


def test_an_upload_rides_out_503s_and_arrives_whole(server: dict, a_file: Path) -> None:
    st = server["state"]
    st["fail"] = 3
    sha = hashlib.sha256(a_file.read_bytes()).hexdigest()
    api = WorkerApi(server["url"], "nlw_t", FAST)
    try:
        answer = api.upload(JOB, "checkpoint", a_file, sha)
    finally:
        api.close()
    assert answer == {"stored": "checkpoint", "sha256": sha}
    assert len(st["requests"]) == 4 and set(st["requests"]) == {("PUT", job_path(JOB, "checkpoint"))}
    # every attempt sent the whole file again (the body is re-read from the start), and what the
    # server stored hashes as the file does
    assert [hashlib.sha256(b).hexdigest() for b in st["bodies"]] == [sha] * 4
    assert hashlib.sha256(st["stored"]).hexdigest() == sha


def test_a_lasting_503_ends_in_a_clear_error(server: dict, a_file: Path) -> None:
    st = server["state"]
    st["fail"] = 100
    api = WorkerApi(server["url"], "nlw_t", FAST)
    with pytest.raises(ApiError) as info:
        api.upload(JOB, "result", a_file, hashlib.sha256(a_file.read_bytes()).hexdigest())
    api.close()
    assert len(st["requests"]) == 5 and info.value.status == 503 and info.value.attempts == 5
    assert str(info.value) == f"PUT {job_path(JOB, 'result')}: 503 try later (503) (after 5 attempts)"


def test_a_400_is_not_retried(server: dict, a_file: Path) -> None:
    st = server["state"]
    st["refuse"] = True
    api = WorkerApi(server["url"], "nlw_t", FAST)
    with pytest.raises(ApiError) as info:
        api.upload(JOB, "checkpoint", a_file, "f" * 64)
    api.close()
    assert len(st["requests"]) == 1 and info.value.status == 400 and info.value.attempts == 1
    assert str(info.value) == f"PUT {job_path(JOB, 'checkpoint')}: 400 X-Content-SHA256: not a hex SHA-256"


@pytest.mark.parametrize("headers", [{"Retry-After": "0"}, {}], ids=["with Retry-After", "without"])
def test_a_429_is_never_retried(server: dict, a_file: Path, headers: dict) -> None:
    st = server["state"]
    st.update(fail=2, code=429, headers=headers)
    api = WorkerApi(server["url"], "nlw_t", FAST)
    sha = hashlib.sha256(a_file.read_bytes()).hexdigest()
    try:
        with pytest.raises(ApiError) as info:
            api.upload(JOB, "checkpoint", a_file, sha)
    finally:
        api.close()
    assert info.value.status == 429 and info.value.attempts == 1
    assert len(st["requests"]) == 1


def test_a_download_rides_out_502s_and_a_bad_hash(server: dict, tmp_path: Path) -> None:
    st = server["state"]
    st.update(fail=2, code=502, served=b"\x89HDF\r\n\x1a\n" + b"x" * 300_000, wrong_hash=1)
    dest = tmp_path / "got.h5"
    api = WorkerApi(server["url"], "nlw_t", FAST)
    try:
        assert api.download(JOB, "checkpoint", dest) is True
    finally:
        api.close()
    assert dest.read_bytes() == st["served"] and len(st["requests"]) == 4  # 2 x 502, 1 bad hash, 1 good
    assert [p.name for p in tmp_path.iterdir()] == ["got.h5"]  # no temp file left behind


def test_a_post_that_reached_the_server_is_not_repeated(server: dict) -> None:
    st = server["state"]
    st["fail"] = 1
    api = WorkerApi(server["url"], "nlw_t", FAST)
    with pytest.raises(ApiError) as info:
        api.post_json(JOB, "deliveries")  # repeating it would count a delivery twice
    assert info.value.status == 503 and len(st["requests"]) == 1
    assert api.post_json(JOB, "deliveries") == {"deliveries": 2}
    api.close()


def test_no_server_is_retried_then_named() -> None:
    port = free_port()  # nothing listens there: the POST never left, so it is retried too
    api = WorkerApi(f"http://127.0.0.1:{port}", "nlw_t", FAST)
    for call in (lambda: api.get_json(JOB, "spec"), lambda: api.post_json(JOB, "deliveries")):
        with pytest.raises(ApiError) as info:
            call()
        assert info.value.status == 0 and info.value.attempts == 5
        assert "ConnectError" in str(info.value) and "(5 attempts)" in str(info.value)
    api.close()


def test_the_python_client_shares_the_policy(server: dict) -> None:
    """`Client` retries a 503 through the same helper, honouring its Retry-After."""
    st = server["state"]
    st.update(fail=2, code=503, headers={"Retry-After": "0"}, served=b'{"status": "ok"}')
    with Client(server["url"], "t", retries=3, backoff_s=0.01) as c:
        assert c.request("GET", "/healthz").json() == {"status": "ok"}
        assert c.policy == http_retry.Backoff(3, 0.01, 8.0)
    assert len(st["requests"]) == 3


@pytest.mark.parametrize("headers, expected", [({"Retry-After": "7"}, 7.0), ({"Retry-After": "date"}, 30.0),
                                               ({}, None)], ids=["seconds", "HTTP date", "none"])
def test_the_python_client_never_retries_a_429_and_hands_its_retry_after_over(
        server: dict, headers: dict, expected: float | None) -> None:
    if headers.get("Retry-After") == "date":
        headers = {"Retry-After": format_datetime(datetime.now(UTC) + timedelta(seconds=30), usegmt=True)}
    st = server["state"]
    st.update(fail=5, code=429, headers=headers)
    with Client(server["url"], "t", retries=3, backoff_s=0.01) as c:
        with pytest.raises(APIError) as info:
            c.request("GET", "/jobs")
    assert len(st["requests"]) == 1  # answered at once: the caller decides whether to come back
    err = info.value
    assert type(err) is APIError and err.status_code == 429 and err.detail == "try later (429)"
    if expected is None:
        assert err.retry_after_s is None
    else:
        assert expected - 5 <= err.retry_after_s <= expected


def test_retry_after_and_backoff_bounds() -> None:
    def answer(value: str) -> httpx.Response:
        return httpx.Response(503, headers={"Retry-After": value})

    assert http_retry.retry_after_s(answer("7")) == 7.0
    later = format_datetime(datetime.now(UTC) + timedelta(seconds=30), usegmt=True)
    assert 25 <= http_retry.retry_after_s(answer(later)) <= 30
    assert http_retry.retry_after_s(answer("soon")) is None
    policy = http_retry.Backoff(retries=5, backoff_s=1.0, backoff_max_s=4.0)
    assert policy.delay(0, answer("100")) == 4.0  # a server's wish is capped too
    for k in range(6):
        d = min(4.0, 2.0 ** k)
        assert d / 2 <= policy.delay(k) <= d
    assert http_retry.transient(httpx.Response(504)) and not http_retry.transient(httpx.Response(404))
    assert not http_retry.transient(httpx.Response(429))
    assert not http_retry.transient(httpx.Response(429, headers={"Retry-After": "1"}))  # a 4xx all the same
    assert http_retry.transient(httpx.Response(503, headers={"Retry-After": "1"}))
    with pytest.raises(ValueError, match=r"retries = -1: must be a number >= 0"):
        http_retry.Backoff(retries=-1)
