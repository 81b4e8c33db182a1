"""Tokens never in logs (issue 21): the access log and trace log of a real `uvicorn backend.main:app`
serving real requests hold no token, and the app's own loggers mask Authorization headers and URL
passwords. The login link carries the token in the URL fragment, which a browser never sends.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from harness import free_port, wait_for
from test_api_support import REDIS_URL, ROOT, Api, make_settings

from backend.crud import create_user
from backend.db import Database
from backend.log_redaction import MASK, redact

pytest_plugins = ["test_api_support"]  # the shared fixtures


@pytest.mark.parametrize(("text", "masked"), [
    ("GET /?token=nl_abcdefghijklmnopqrstuvwxyz0123456789 HTTP/1.1", "GET /?token=*** HTTP/1.1"),
    ("/api/v1/jobs?status=queued&token=abc&limit=5", "/api/v1/jobs?status=queued&token=***&limit=5"),
    ("/x?access_token=abc#y", "/x?access_token=***#y"),
    ("'query_string': b'token=abc'", "'query_string': b'token=***'"),  # a raw ASGI scope at trace level
    ("Authorization: Bearer opaque.value", "Authorization: Bearer ***"),
    ("[(b'authorization', b'Bearer abc')]", "[(b'authorization', b'Bearer ***')]"),
    ("stray nl_0123456789abcdefghij in text", "stray nl_*** in text"),
    ("redis://:s3cret@redis:6379/0", "redis://:***@redis:6379/0"),
    ("postgresql+psycopg://nacrelab:pw@db:5432/nacrelab", "postgresql+psycopg://nacrelab:***@db:5432/nacrelab"),
    ("redis://127.0.0.1:6379/0 and /jobs?status=queued", "redis://127.0.0.1:6379/0 and /jobs?status=queued"),
    ("csrftokens=1", "csrftokens=1"),  # a name that only contains "token" is not a secret parameter
])
def test_redact(text: str, masked: str) -> None:
    assert redact(text) == masked


def test_a_real_servers_access_and_trace_log_hold_no_token(tmp_path: Path, flushed_redis) -> None:  # noqa: ANN001
    """uvicorn's own access log (on by default; the Docker image runs it) and its trace log (the ASGI
    scope with the raw query string) of requests that carry the token in the query string."""
    settings = make_settings(tmp_path)
    db = Database(settings)
    db.migrate()
    with db.session() as s:
        token = create_user(s, "alice")[1]
    db.dispose()
    port = free_port()
    env = {**os.environ, "NACRELAB_DATA_DIR": str(settings.data), "REDIS_URL": REDIS_URL,
           "NACRELAB_SCHEDULER_ENABLED": "false"}
    env.pop("DATABASE_URL", None)
    log_path = tmp_path / "uvicorn.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "backend.main:app", "--host", "127.0.0.1",
                                 "--port", str(port), "--log-level", "trace"],
                                cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        def up() -> bool:
            assert proc.poll() is None, log_path.read_text()
            try:
                return httpx.get(f"{base}/healthz", timeout=2).status_code == 200
            except httpx.HTTPError:
                return False

        wait_for(up, 60, 0.2, "uvicorn")
        auth = {"Authorization": f"Bearer {token}"}
        assert httpx.get(f"{base}/?token={token}").status_code == 200  # an old-style login link
        assert httpx.get(f"{base}/api/v1/jobs?status=queued&token={token}", headers=auth).status_code == 200
        assert httpx.get(f"{base}/api/v1/me?access_token=opaque-secret-1", headers=auth).status_code == 200
        assert httpx.get(f"{base}/api/v1/me", headers={"Authorization": "Bearer nl_wrong_but_secret_000"}
                         ).status_code == 401

        def logged() -> str:  # the access line of the last request is written after its response
            text = log_path.read_text()
            return text if '"GET /api/v1/me HTTP/1.1" 401' in text else ""

        text = wait_for(logged, 10, 0.1, "the access log lines")
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    for secret in (token, token[3:], "opaque-secret-1", "nl_wrong_but_secret_000"):
        assert secret not in text
    assert f'"GET /?token={MASK} HTTP/1.1" 200' in text
    assert f'"GET /api/v1/jobs?status=queued&token={MASK} HTTP/1.1" 200' in text
    assert f'"GET /api/v1/me?access_token={MASK} HTTP/1.1" 200' in text
    assert f"b'status=queued&token={MASK}'" in text  # the trace log's ASGI scope, masked too


def test_the_apps_loggers_mask_authorization_and_url_passwords(
        tmp_path: Path, flushed_redis, caplog: pytest.LogCaptureFixture) -> None:  # noqa: ANN001
    """Whatever handler writes the app's records (here pytest's, added after the app was built), a
    header, a token or a password in a logged URL is already masked in the record."""
    a = Api(make_settings(tmp_path))
    try:
        with caplog.at_level(logging.INFO):
            log = logging.getLogger("nacrelab.api")
            log.info("request headers %s", {"authorization": f"Bearer {a.tokens['alice']}"})
            log.warning("broker at %s, registry at %s", "redis://:hunter2@redis:6379/0",
                        "postgresql+psycopg://nacrelab:hunter3@db/nacrelab")
            try:
                raise RuntimeError(f"bad token {a.tokens['bob']}")
            except RuntimeError:
                log.exception("failed")
            assert a.client.get("/api/v1/me", headers=a.h("alice")).status_code == 200
        text = caplog.text + "".join(r.getMessage() for r in caplog.records)
        for secret in (a.tokens["alice"], a.tokens["bob"], "hunter2", "hunter3"):
            assert secret not in text
        assert "'Bearer ***'" in text and "redis://:***@redis:6379/0" in text and "nl_***" in text
    finally:
        a.close()

